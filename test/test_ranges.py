"""Tests of the range table and the enums parsed at the edges."""

import argparse

from dr_stereo_ros import ranges
from dr_stereo_ros.inference.devices import Device, DeviceChoice, Precision, TORCH_PRECISIONS
from dr_stereo_ros.processing import PARAMETERS, ProcessingSettings
from dr_stereo_ros.processing.loading import ModelSettings
import pytest


def test_a_range_checks_and_describes_itself():
    """Bounds inclusive unless open; NaN, inf, bools and strings are refused."""
    assert ranges.DOWNSCALE.check(0.05) == 0.05 and 1.0 in ranges.DOWNSCALE
    for bad in (0.04, 1.01, float('nan'), float('inf'), True, '0.5'):
        assert bad not in ranges.DOWNSCALE
    with pytest.raises(ValueError, match=r'downscale must be in \[0.05, 1\], got 0'):
        ranges.DOWNSCALE.check(0)
    assert 0.0 not in ranges.PLAYBACK_RATE and ranges.PLAYBACK_RATE.describe() == '> 0'
    with pytest.raises(ValueError, match=r'iterations must be in \[0, 64\] \(0 = the '):
        ranges.ITERATIONS.check(65)


def test_parameters_and_settings_share_the_table():
    """Every numeric parameter's descriptor bounds are its Range's; settings refuse alike."""
    numeric = {spec.name: spec for spec in PARAMETERS
               if isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool)}
    assert all(spec.limits is not None for spec in numeric.values())
    assert (numeric['downscale'].minimum, numeric['downscale'].maximum) == (0.05, 1.0)
    assert numeric['queue_size'].limits is ranges.QUEUE_SIZE
    with pytest.raises(ValueError, match='downscale must be in'):
        ProcessingSettings(downscale=0.01)
    with pytest.raises(ValueError, match='max_depth must be in'):
        ProcessingSettings(max_depth=2e6)


def test_argparse_types_give_usage_errors_naming_the_range(capsys):
    """The command lines check their numbers against the same table."""
    parser = argparse.ArgumentParser()
    parser.add_argument('--threads', type=ranges.argument(ranges.THREADS))
    parser.add_argument('--rate', type=ranges.argument(ranges.PLAYBACK_RATE, float))
    assert parser.parse_args(['--threads', '3', '--rate', '0.5']).rate == 0.5
    for argv, message in ((['--threads', '0'], '--threads must be >= 1, got 0'),
                          (['--threads', 'x'], "--threads must be a whole number, got 'x'"),
                          (['--rate', '0'], '--rate must be > 0, got 0.0')):
        with pytest.raises(SystemExit):
            parser.parse_args(argv)
        assert f'argument {argv[0]}: {message}' in capsys.readouterr().err


def test_precision_and_device_are_parsed_once_with_the_valid_values():
    """Strings typed by users become enums; a bad one names the choices."""
    assert Precision.parse('bf16') is Precision.BF16 and str(Precision.BF16) == 'bf16'
    with pytest.raises(ValueError, match='choose one of auto, fp32, bf16, fp16$'):
        Precision.parse('int8', TORCH_PRECISIONS)
    with pytest.raises(ValueError, match="unknown precision 'fp64'; choose one of auto, fp32"):
        Precision.parse('fp64')
    assert DeviceChoice.parse('cuda:1') == DeviceChoice(Device.CUDA, 1)
    assert str(DeviceChoice.parse('CPU')) == 'cpu' and DeviceChoice.parse('auto').index is None
    for bad in ('gpu', 'cpu:0', 'cuda:-1', 'cuda:x'):
        with pytest.raises(ValueError, match="use 'auto', 'cpu', 'cuda' or 'cuda:N'"):
            DeviceChoice.parse(bad)
    model = ModelSettings(device='cuda:0', precision='fp16')
    assert model.precision is Precision.FP16 and model.device == 'cuda:0'
    with pytest.raises(ValueError, match='unknown precision'):
        ModelSettings(precision='half')
