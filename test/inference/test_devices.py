"""Device selection: CUDA availability and index checks, with torch.cuda patched (no GPU)."""

from dr_stereo_ros.inference.devices import resolve_device
import pytest
import torch


@pytest.fixture
def two_gpus(monkeypatch):
    """Pretend CUDA is available with two visible devices."""
    monkeypatch.setattr(torch.cuda, 'is_available', lambda: True)
    monkeypatch.setattr(torch.cuda, 'device_count', lambda: 2)


@pytest.mark.parametrize('name, expected', [
    ('auto', torch.device('cuda')), ('cuda', torch.device('cuda')),
    ('cuda:0', torch.device('cuda', 0)), ('cuda:1', torch.device('cuda', 1)),
    ('cpu', torch.device('cpu')),
])
def test_existing_cuda_devices_resolve(two_gpus, name, expected):
    """Indices below the device count, 'cuda', 'auto' and 'cpu' are accepted."""
    assert resolve_device(name) == expected


@pytest.mark.parametrize('name', ['cuda:2', 'cuda:7'])
def test_cuda_index_beyond_the_device_count_is_refused(two_gpus, name):
    """cuda:N with N >= device_count fails here, not later in model.to()."""
    with pytest.raises(ValueError) as info:
        resolve_device(name)
    message = str(info.value)
    assert repr(name) in message and '2 visible CUDA devices' in message
    assert 'cuda:0 .. cuda:1' in message and "'auto'" in message


def test_single_gpu_message(monkeypatch):
    """With one device the message names just cuda:0."""
    monkeypatch.setattr(torch.cuda, 'is_available', lambda: True)
    monkeypatch.setattr(torch.cuda, 'device_count', lambda: 1)
    with pytest.raises(ValueError, match=r'1 visible CUDA device \(cuda:0, after'):
        resolve_device('cuda:1')


@pytest.mark.parametrize('build, why', [
    (None, 'this PyTorch build has no CUDA support'),
    ('12.4', 'no CUDA device or driver was found'),
])
def test_cuda_unavailable_says_why(monkeypatch, build, why):
    """CUDA requested without CUDA: auto falls back to the CPU, cuda[:N] is refused."""
    monkeypatch.setattr(torch.cuda, 'is_available', lambda: False)
    monkeypatch.setattr(torch.version, 'cuda', build)
    assert resolve_device('auto') == torch.device('cpu')
    for name in ('cuda', 'cuda:0'):
        with pytest.raises(ValueError, match='CUDA is not available') as info:
            resolve_device(name)
        assert why in str(info.value) and "use 'cpu' or 'auto'" in str(info.value)


@pytest.mark.parametrize('name, message', [
    ('gpu', 'unknown device'), ('cuda:-1', 'unknown device'), ('meta', 'unknown device'),
])
def test_unknown_or_unsupported_devices(name, message):
    """Bad names and device types give a ValueError naming the choices."""
    with pytest.raises(ValueError, match=message):
        resolve_device(name)
