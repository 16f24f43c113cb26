"""Colourised RGB uint8 previews of disparity, depth, error and uncertainty (no value: black)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence, Union

import cv2
import numpy as np

DISPARITY_COLORMAP = cv2.COLORMAP_TURBO
UNCERTAINTY_COLORMAP = cv2.COLORMAP_VIRIDIS


def apply_colormap(values: np.ndarray, vmin: float, vmax: float,
                   colormap: int = DISPARITY_COLORMAP) -> np.ndarray:
    """
    Return (H, W, 3) uint8 RGB of 2-D ``values`` (else ValueError) through an OpenCV map.

    ``vmin`` maps to the first colour, ``vmax`` to the last; out of range is clipped,
    non-finite black.
    """
    values = np.asarray(values, np.float64)
    if values.ndim != 2:
        msg = f'expected a 2-D map, got shape {values.shape}'
        raise ValueError(msg)
    finite = np.isfinite(values)
    span = float(vmax) - float(vmin)
    scaled = np.zeros(values.shape, np.float64)
    if span > 0:
        scaled[finite] = (values[finite] - vmin) / span
    index = np.rint(np.clip(scaled, 0.0, 1.0) * 255).astype(np.uint8)
    bgr = cv2.applyColorMap(index, colormap)
    rgb = np.ascontiguousarray(bgr[..., ::-1])
    rgb[~finite] = 0
    return rgb


def colourize_disparity(disparity: np.ndarray, vmin: Optional[float] = None,
                        vmax: Optional[float] = None) -> np.ndarray:
    """Return a Turbo-coloured disparity map (default range: the finite values; NaN/inf black)."""
    disparity = np.asarray(disparity, np.float64)
    finite = disparity[np.isfinite(disparity)]
    if vmin is None:
        vmin = float(finite.min()) if finite.size else 0.0
    if vmax is None:
        vmax = float(finite.max()) if finite.size else 1.0
    return apply_colormap(disparity, vmin, vmax, DISPARITY_COLORMAP)


def colourize_uncertainty(uncertainty: np.ndarray) -> np.ndarray:
    """Return a Viridis-coloured (H, W) uncertainty map on [0, 1]; non-finite black."""
    return apply_colormap(uncertainty, 0.0, 1.0, UNCERTAINTY_COLORMAP)


def colourize_depth(depth_m: np.ndarray, min_depth: float, max_depth: float) -> np.ndarray:
    """Return a Turbo depth map, ``min_depth`` red to ``max_depth`` blue (else ValueError)."""
    if not 0.0 <= min_depth < max_depth:
        msg = f'need 0 <= min_depth < max_depth, got {min_depth} and {max_depth}'
        raise ValueError(msg)
    depth = np.asarray(depth_m, np.float64)
    return apply_colormap(max_depth - depth, 0.0, max_depth - min_depth, DISPARITY_COLORMAP)


def colourize_error(error: np.ndarray, max_error: float = 8.0,
                    valid: Optional[np.ndarray] = None) -> np.ndarray:
    """Return a Turbo absolute-error map, 0 to ``max_error`` (> 0); holes show as maximum."""
    if max_error <= 0:
        msg = f'max_error must be > 0, got {max_error}'
        raise ValueError(msg)
    error = np.abs(np.asarray(error, np.float64))
    if valid is None:
        valid = np.isfinite(error)
    valid = np.asarray(valid, bool)
    shown = np.where(np.isfinite(error), error, max_error)
    shown[~valid] = np.nan
    return apply_colormap(shown, 0.0, max_error, DISPARITY_COLORMAP)


def to_rgb(image: np.ndarray) -> np.ndarray:
    """Return an (H, W, 3) uint8 RGB copy of an (H, W[, 1 or 3]) uint8 image; else ValueError."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        msg = f'expected a uint8 image, got {image.dtype}'
        raise ValueError(msg)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    if image.ndim == 2:
        return np.repeat(image[..., None], 3, axis=2)
    if image.ndim == 3 and image.shape[2] == 3:
        return image.copy()
    msg = f'expected a gray or RGB image, got shape {image.shape}'
    raise ValueError(msg)


def side_by_side(images: Sequence[np.ndarray], labels: Optional[Sequence[str]] = None, *,
                 gap: int = 4, columns: Optional[int] = None) -> np.ndarray:
    """
    Return the images tiled row-major in ``columns`` (default one row), labelled if given.

    Images take the first one's size. ValueError for no images or a label count mismatch.
    """
    if not images:
        msg = 'side_by_side needs at least one image'
        raise ValueError(msg)
    if labels is not None and len(labels) != len(images):
        msg = f'got {len(labels)} labels for {len(images)} images'
        raise ValueError(msg)
    height, width = np.asarray(images[0]).shape[:2]
    header = 0 if labels is None else max(14, height // 16)
    tiles = []
    for i, image in enumerate(images):
        tile = to_rgb(image)
        if tile.shape[:2] != (height, width):
            tile = cv2.resize(tile, (width, height), interpolation=cv2.INTER_AREA)
        if header:
            strip = np.zeros((header, width, 3), np.uint8)  # text is clipped to the strip
            cv2.putText(strip, str(labels[i]), (3, header - max(3, header // 4)),
                        cv2.FONT_HERSHEY_SIMPLEX, header / 28.0, (255, 255, 255), 1,
                        cv2.LINE_AA)
            tile = np.concatenate([strip, tile], axis=0)
        tiles.append(tile)
    columns = len(tiles) if columns is None else max(1, int(columns))
    rows = -(-len(tiles) // columns)
    th, tw = tiles[0].shape[:2]
    canvas = np.zeros((rows * th + (rows - 1) * gap, columns * tw + (columns - 1) * gap, 3),
                      np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, columns)
        y, x = r * (th + gap), c * (tw + gap)
        canvas[y:y + th, x:x + tw] = tile
    return canvas


def write_png(path: Union[str, Path], rgb: np.ndarray) -> Path:
    """Write an RGB or gray uint8 image as PNG, making parents; ValueError, OSError on failure."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    image = np.asarray(rgb)
    if image.dtype != np.uint8:
        msg = f'write_png needs uint8, got {image.dtype}'
        raise ValueError(msg)
    bgr = image[..., ::-1] if image.ndim == 3 else image
    if not cv2.imwrite(str(path), np.ascontiguousarray(bgr)):
        msg = f'could not write {path}'
        raise OSError(msg)
    return path
