"""
Colourised previews of disparity, depth, error and uncertainty maps (RGB uint8).

Colour maps: Turbo for disparity, depth and error (blue = low / far, red = high /
near), Viridis for uncertainty on a fixed [0, 1] scale. Pixels without a value
(NaN, +-inf) are black, which neither map uses. For depth, near is red like a large
disparity. For error maps, a hole in the prediction is an error and shows as the
maximum error; only pixels without ground truth are black.
"""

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
    Return (H, W, 3) uint8 RGB of ``values`` through an OpenCV colour map.

    ``vmin`` maps to the colour map's first entry, ``vmax`` to its last. Values outside
    the range are clipped; non-finite values are black.

    :param values: (H, W) array.
    :param vmin: value of the first colour.
    :param vmax: value of the last colour (> vmin; equal gives the first colour).
    :param colormap: an OpenCV ``cv2.COLORMAP_*`` constant.
    :raises ValueError: when ``values`` is not 2-D.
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
    """
    Return a Turbo-coloured disparity map (NaN/inf black).

    :param disparity: (H, W) disparity in px.
    :param vmin: value shown dark blue (default: smallest finite value).
    :param vmax: value shown dark red (default: largest finite value).
    """
    disparity = np.asarray(disparity, np.float64)
    finite = disparity[np.isfinite(disparity)]
    if vmin is None:
        vmin = float(finite.min()) if finite.size else 0.0
    if vmax is None:
        vmax = float(finite.max()) if finite.size else 1.0
    return apply_colormap(disparity, vmin, vmax, DISPARITY_COLORMAP)


def colourize_uncertainty(uncertainty: np.ndarray) -> np.ndarray:
    """
    Return a Viridis-coloured uncertainty map on the fixed scale [0, 1].

    :param uncertainty: (H, W) values in [0, 1] (clipped); non-finite is black.
    """
    return apply_colormap(uncertainty, 0.0, 1.0, UNCERTAINTY_COLORMAP)


def colourize_depth(depth_m: np.ndarray, min_depth: float, max_depth: float) -> np.ndarray:
    """
    Return a Turbo-coloured depth map: ``min_depth`` red (near), ``max_depth`` blue.

    NaN, -inf (too close) and +inf (out of range) are black.

    :param depth_m: (H, W) depth in metres.
    :param min_depth: depth shown with the last (red) colour.
    :param max_depth: depth shown with the first (blue) colour.
    :raises ValueError: unless ``0 <= min_depth < max_depth``.
    """
    if not 0.0 <= min_depth < max_depth:
        msg = f'need 0 <= min_depth < max_depth, got {min_depth} and {max_depth}'
        raise ValueError(msg)
    depth = np.asarray(depth_m, np.float64)
    return apply_colormap(max_depth - depth, 0.0, max_depth - min_depth, DISPARITY_COLORMAP)


def colourize_error(error: np.ndarray, max_error: float = 8.0,
                    valid: Optional[np.ndarray] = None) -> np.ndarray:
    """
    Return a Turbo-coloured absolute error map from 0 (blue) to ``max_error`` (red).

    A non-finite error on a valid pixel (a hole) is shown as ``max_error``; pixels
    outside ``valid`` are black.

    :param error: (H, W) absolute disparity error in px.
    :param max_error: error shown with the last colour (> 0).
    :param valid: (H, W) bool, pixels with ground truth (default: finite ``error``).
    :raises ValueError: for a non-positive ``max_error``.
    """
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
    """
    Return an (H, W, 3) uint8 RGB copy of a gray or RGB uint8 image.

    :param image: (H, W), (H, W, 1) or (H, W, 3) uint8.
    :raises ValueError: for other shapes or dtypes.
    """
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
    Return the images tiled in a grid (row-major) with optional labels above each.

    Images are resized to the first image's size; gray images become RGB.

    :param images: uint8 gray or RGB images.
    :param labels: one caption per image (or None).
    :param gap: black pixels between tiles.
    :param columns: tiles per row (default: all in one row).
    :raises ValueError: on no images or a label count that differs from the images.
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
    """
    Write an RGB (or gray) uint8 image as PNG, creating parent directories.

    :param path: destination file.
    :param rgb: (H, W, 3) RGB or (H, W) gray uint8 image.
    :return: the path written.
    :raises ValueError: for a non-uint8 image.
    :raises OSError: when OpenCV cannot write the file.
    """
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
