"""ONNX export of a DR-Stereo network at one input size and update count."""

from __future__ import annotations

from dataclasses import dataclass
import hashlib
import os
from pathlib import Path
import tempfile
from typing import Dict, Optional, Tuple, Union
import warnings

import torch
from torch import nn

from ..model import DRStereo
from ..model.checkpoint import preset_name
from ..model.efficientnet_lite import inline_same_padding

#: Bump when the exported graph changes for the same weights and settings (the
#: cache key includes it, so old cached files are not reused).
EXPORT_VERSION = 1
DEFAULT_OPSET = 17
INPUT_CONVENTION = ('RGB, 0..255, float32, NCHW (1, 3, H, W); the image edge-padded '
                    'right and bottom to the exported H, W (multiples of 32)')
INPUT_NAMES = ('left', 'right')
OUTPUT_NAMES = ('disparity', 'uncertainty')


@dataclass(frozen=True)
class ExportSpec:
    """What an export is specific to: height, width (multiples of 32), GRU updates, opset."""

    height: int
    width: int
    iterations: int
    opset: int = DEFAULT_OPSET

    def __post_init__(self) -> None:
        """Refuse sizes the network cannot run at."""
        if self.height < 32 or self.width < 32 or self.height % 32 or self.width % 32:
            msg = (f'export size {self.height}x{self.width} must be multiples of 32 '
                   '(pad the images: the estimator does)')
            raise ValueError(msg)
        if self.iterations < 1:
            msg = f'iterations must be >= 1, got {self.iterations}'
            raise ValueError(msg)

    @property
    def size(self) -> Tuple[int, int]:
        """Return (height, width)."""
        return self.height, self.width


class _Exported(nn.Module):
    """The network as a function of two images with two tensor outputs."""

    def __init__(self, model: DRStereo, iterations: int) -> None:
        super().__init__()
        self.model = model
        self.iterations = iterations

    def forward(self, left: torch.Tensor, right: torch.Tensor
                ) -> Tuple[torch.Tensor, torch.Tensor]:
        out = self.model(left, right, iters=self.iterations)
        return out.disparity, out.uncertainty.clamp(0.0, 1.0)


def file_sha256(path: Union[str, Path]) -> str:
    """Return the hex sha256 of a file (a checkpoint's identity)."""
    digest = hashlib.sha256()
    with open(path, 'rb') as f:
        for block in iter(lambda: f.read(1 << 20), b''):
            digest.update(block)
    return digest.hexdigest()


def state_sha256(model: nn.Module) -> str:
    """Return the hex sha256 of a network's weights (for one without a file)."""
    digest = hashlib.sha256()
    for name, tensor in sorted(model.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().float().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def export_metadata(model: DRStereo, spec: ExportSpec, weights_sha256: str
                    ) -> Dict[str, str]:
    """Return the ``metadata_props`` of an export of ``model`` at ``spec``."""
    return {
        'producer': 'dr_stereo_ros',
        'export_version': str(EXPORT_VERSION),
        'preset': preset_name(model.config),
        'weights_sha256': weights_sha256,
        'height': str(spec.height),
        'width': str(spec.width),
        'iterations': str(spec.iterations),
        'udr_step': repr(float(model.config.udr_step)),
        'opset': str(spec.opset),
        'input_convention': INPUT_CONVENTION,
        'outputs': ('disparity: (1, 1, H, W) float32 left-view pixels at the padded '
                    'size; uncertainty: (1, 1, H, W) float32 in [0, 1]'),
    }


def export_onnx(model: DRStereo, path: Union[str, Path], spec: ExportSpec,
                weights_sha256: str) -> Path:
    """
    Write ``model`` as an ONNX file at ``spec``, atomically; return ``path``.

    ``model``: fp32, contiguous, on the CPU (else ValueError); its SAME-padded
    convolutions are made plain in place.
    """
    import onnx  # lazy: only exports need it

    path = Path(path)
    _check_exportable(model)
    inline_same_padding(model)  # fixed kernel shapes (a no-op for an estimator's network)
    wrapped = _Exported(model, spec.iterations).eval()
    example = torch.full((1, 3, spec.height, spec.width), 128.0)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(suffix='.onnx.tmp', dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        with torch.no_grad(), warnings.catch_warnings():
            # The tracer warns about every shape check it freezes: the graph is
            # specific to this size by design.
            warnings.simplefilter('ignore')
            torch.onnx.export(wrapped, (example, example.clone()), str(tmp),
                              opset_version=spec.opset, dynamo=False,
                              input_names=list(INPUT_NAMES),
                              output_names=list(OUTPUT_NAMES), do_constant_folding=True)
        proto = onnx.load(str(tmp))
        for key, value in export_metadata(model, spec, weights_sha256).items():
            entry = proto.metadata_props.add()
            entry.key, entry.value = key, value
        onnx.save(proto, str(tmp))
        tmp.chmod(0o644)  # mkstemp's 0600 would hide the file from other users
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _check_exportable(model: DRStereo) -> None:
    for name, tensor in list(model.named_parameters()) + list(model.named_buffers()):
        if tensor.is_floating_point() and tensor.dtype != torch.float32:
            msg = f'export needs an fp32 network; {name} is {tensor.dtype}'
            raise ValueError(msg)
        if tensor.device.type != 'cpu':
            msg = f'export runs on the CPU; {name} is on {tensor.device}'
            raise ValueError(msg)


def read_metadata(path: Union[str, Path]) -> Dict[str, str]:
    """Return the ``metadata_props`` of an ONNX file."""
    import onnx

    proto = onnx.load(str(path), load_external_data=False)
    return {p.key: p.value for p in proto.metadata_props}


def default_cache_dir() -> Path:
    """Return ``$DR_STEREO_CACHE``, else ``$XDG_CACHE_HOME/dr_stereo_ros/onnx``."""
    explicit = os.environ.get('DR_STEREO_CACHE')
    if explicit:
        return Path(explicit)
    base = os.environ.get('XDG_CACHE_HOME') or str(Path.home() / '.cache')
    return Path(base) / 'dr_stereo_ros' / 'onnx'


def cached_export(model: DRStereo, spec: ExportSpec, weights_sha256: str,
                  cache_dir: Optional[Union[str, Path]] = None) -> Path:
    """Return the cached export of ``model`` at ``spec``, exporting it on a miss."""
    directory = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    step = f'{float(model.config.udr_step):g}'.replace('.', 'p')
    name = (f'dr_stereo_{weights_sha256[:16]}_{spec.height}x{spec.width}_'
            f'it{spec.iterations}_udr{step}_op{spec.opset}_v{EXPORT_VERSION}.onnx')
    path = directory / name
    if not path.is_file():
        export_onnx(model, path, spec, weights_sha256)
    return path
