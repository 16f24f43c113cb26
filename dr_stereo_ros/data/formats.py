"""File formats of stereo datasets: PFM, KITTI 16-bit PNG disparity, Middlebury calib.txt."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Tuple, Union

import cv2
import numpy as np

from ..geometry import StereoCalibration

PathLike = Union[str, Path]


# ----------------------------------------------------------------------------- PFM


def read_pfm(path: PathLike) -> np.ndarray:
    """Read a PFM file as (H, W) or (H, W, 3) float32, top row first; ValueError if invalid."""
    path = Path(path)
    with open(path, 'rb') as f:
        kind = f.readline().strip()
        if kind not in (b'PF', b'Pf'):
            msg = f'{path}: not a PFM file (header {kind[:8]!r})'
            raise ValueError(msg)
        dims = f.readline()
        while dims.strip().startswith(b'#') or not dims.strip():
            dims = f.readline()
            if not dims:
                break
        try:
            width, height = (int(v) for v in dims.split())
            scale = float(f.readline().strip())
        except ValueError as err:
            msg = f'{path}: malformed PFM header'
            raise ValueError(msg) from err
        channels = 3 if kind == b'PF' else 1
        dtype = '<f4' if scale < 0 else '>f4'
        data = np.frombuffer(f.read(), dtype=dtype)
    expected = width * height * channels
    if data.size < expected:
        msg = f'{path}: PFM holds {data.size} values, expected {expected}'
        raise ValueError(msg)
    shape = (height, width, 3) if channels == 3 else (height, width)
    array = data[:expected].reshape(shape)[::-1]
    return np.ascontiguousarray(array, dtype=np.float32)


def write_pfm(path: PathLike, array: np.ndarray, *, little_endian: bool = True) -> Path:
    """Write an (H, W) or (H, W, 3) array as float32 PFM (else ValueError); return the path."""
    array = np.asarray(array, np.float32)
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[..., 0]
    if array.ndim == 2:
        kind = b'Pf'
    elif array.ndim == 3 and array.shape[2] == 3:
        kind = b'PF'
    else:
        msg = f'PFM stores (H, W) or (H, W, 3) arrays, got {array.shape}'
        raise ValueError(msg)
    height, width = array.shape[:2]
    dtype = '<f4' if little_endian else '>f4'
    scale = -1.0 if little_endian else 1.0
    path = Path(path)
    with open(path, 'wb') as f:
        f.write(kind + b'\n' + f'{width} {height}\n{scale:g}\n'.encode('ascii'))
        f.write(np.ascontiguousarray(array[::-1]).astype(dtype).tobytes())
    return path


# --------------------------------------------------------------------- KITTI PNGs


def read_kitti_disparity(path: PathLike) -> Tuple[np.ndarray, np.ndarray]:
    """Return (disparity, NaN if unknown; valid) of a KITTI 16-bit PNG; ValueError if not one."""
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
        msg = f'{path}: expected a single-channel 16-bit PNG'
        raise ValueError(msg)
    valid = raw > 0
    disparity = np.where(valid, raw.astype(np.float32) / 256.0, np.nan).astype(np.float32)
    return disparity, valid


def write_kitti_disparity(path: PathLike, disparity: np.ndarray) -> Path:
    """Write (H, W) px disparity (< 256) as a KITTI PNG, unknown as 0; OSError if it fails."""
    d = np.asarray(disparity, np.float64)
    ok = np.isfinite(d) & (d > 0)
    raw = np.zeros(d.shape, np.uint16)
    raw[ok] = np.clip(np.rint(d[ok] * 256.0), 1, 65535).astype(np.uint16)
    if not cv2.imwrite(str(path), raw):
        msg = f'could not write {path}'
        raise OSError(msg)
    return Path(path)


# ----------------------------------------------------------- Middlebury calib.txt


@dataclass(frozen=True)
class MiddleburyCalibration:
    """
    Contents of a Middlebury 2014 / ETH3D ``calib.txt``.

    :ivar cam0: left camera matrix (3x3, px); ``cam1`` the right one.
    :ivar doffs: ``cam1 cx - cam0 cx`` (px).
    :ivar baseline: in millimetres, as stored.
    :ivar ndisp: conservative bound on the disparity levels.
    :ivar extras: the other keys as floats.
    """

    cam0: np.ndarray
    cam1: np.ndarray
    doffs: float
    baseline: float
    width: int
    height: int
    ndisp: int
    extras: Dict[str, float] = field(default_factory=dict)

    def stereo_calibration(self) -> StereoCalibration:
        """Return the :class:`StereoCalibration` (baseline in m, right cx ``cam0 cx + doffs``)."""
        cx_left = float(self.cam0[0, 2])
        return StereoCalibration(
            fx=float(self.cam0[0, 0]), fy=float(self.cam0[1, 1]),
            cx_left=cx_left, cx_right=cx_left + float(self.doffs),
            cy=float(self.cam0[1, 2]), baseline=self.baseline / 1000.0,
            width=self.width, height=self.height)


def read_middlebury_calibration(path: PathLike) -> MiddleburyCalibration:
    """Parse a Middlebury ``calib.txt``; ValueError for bad cam0, cam1, baseline or size."""
    values: Dict[str, str] = {}
    for line in Path(path).read_text().splitlines():
        if '=' in line:
            key, value = line.split('=', 1)
            values[key.strip()] = value.strip()
    missing = [k for k in ('cam0', 'cam1', 'baseline', 'width', 'height') if k not in values]
    if missing:
        msg = f'{path}: calib.txt lacks {", ".join(missing)}'
        raise ValueError(msg)
    try:
        cam0, cam1 = _parse_matrix(values.pop('cam0')), _parse_matrix(values.pop('cam1'))
        baseline = float(values.pop('baseline'))
        width, height = int(values.pop('width')), int(values.pop('height'))
        doffs = float(values.pop('doffs', cam1[0, 2] - cam0[0, 2]))
        ndisp = int(float(values.pop('ndisp', 0)))
        extras = {k: float(v) for k, v in values.items()}
    except ValueError as err:
        msg = f'{path}: malformed calib.txt ({err})'
        raise ValueError(msg) from err
    return MiddleburyCalibration(cam0, cam1, doffs, baseline, width, height, ndisp, extras)


def _parse_matrix(text: str) -> np.ndarray:
    rows = [r.split() for r in text.strip().strip('[]').split(';')]
    matrix = np.array([[float(v) for v in r] for r in rows])
    if matrix.shape != (3, 3):
        msg = f'camera matrix must be 3x3, got {matrix.shape}'
        raise ValueError(msg)
    return matrix


def read_image(path: PathLike) -> np.ndarray:
    """Read an image as (H, W, 3) uint8 RGB (gray replicated, 16-bit scaled); else ValueError."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        msg = f'could not read image {path}'
        raise ValueError(msg)
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    if image.ndim == 2:
        return np.repeat(image[..., None], 3, axis=2)
    if image.shape[2] == 4:
        image = image[..., :3]
    return np.ascontiguousarray(image[..., ::-1])
