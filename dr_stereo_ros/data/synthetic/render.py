"""Rendering a scene into both views, with exact, occlusion-correct ground truth."""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import List, Tuple

import cv2
import numpy as np

from .config import SyntheticConfig
from .photometric import augment_pair, quantize
from .scene import Layer, make_scene, Plane, sample_max_disparity
from .texture import Texture


@dataclass(frozen=True)
class SyntheticSample:
    """
    One rendered stereo pair (numpy, HWC).

    :ivar left_clean: (H, W, 3) uint8 left view before augmentation; ``right_clean`` likewise.
    :ivar left: (H, W, 3) uint8 augmented left view; ``right`` likewise.
    :ivar disparity: (H, W) float32 left-view disparity in px (>= 0).
    :ivar disparity_right: (H, W) float32 right-view disparity (front-most layer).
    :ivar occluded: (H, W) bool, left pixels not visible in the right view.
    :ivar max_disparity: the maximum disparity drawn for this sample.
    """

    left_clean: np.ndarray
    right_clean: np.ndarray
    left: np.ndarray
    right: np.ndarray
    disparity: np.ndarray
    disparity_right: np.ndarray
    occluded: np.ndarray
    max_disparity: float


def render_pair(rng: np.random.Generator, config: SyntheticConfig) -> SyntheticSample:
    """Render one random stereo pair, deterministic in ``rng``'s state and ``config``."""
    height, width = config.height, config.width
    sample_max = sample_max_disparity(rng, config)
    layers = make_scene(rng, config, sample_max)
    left, disp_l, ids_l = render_view(layers, height, width, right_view=False)
    right, disp_r, ids_r = render_view(layers, height, width, right_view=True)
    occluded = occlusion(disp_l, ids_l, disp_r, ids_r)
    np.clip(disp_l, 0.0, sample_max, out=disp_l)  # float rounding only (< 1e-4 px)
    left_clean = quantize(left)
    right_clean = quantize(right)
    if config.augment:
        left_aug, right_aug = augment_pair(rng, config, left_clean, right_clean)
    else:
        left_aug, right_aug = left_clean.copy(), right_clean.copy()
    return SyntheticSample(left_clean, right_clean, left_aug, right_aug, disp_l, disp_r,
                           occluded, float(sample_max))


def render_view(layers: List[Layer], height: int, width: int, *,
                right_view: bool) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Z-buffer the layers into one view; return image, disparity and layer ids."""
    image = np.zeros((height, width, 3), np.float32)
    zbuf = np.full((height, width), -np.inf, np.float32)
    ids = np.full((height, width), -1, np.int16)
    for layer_id, layer in enumerate(layers):
        plane = layer.plane
        if layer.shapes is None:
            x0, y0, x1, y1 = 0, 0, width, height
            mask = None
        else:
            polys = [plane.to_right(s.points) if right_view else s.points
                     for s in layer.shapes]
            allpts = np.concatenate(polys)
            x0 = max(0, int(math.floor(allpts[:, 0].min())))
            y0 = max(0, int(math.floor(allpts[:, 1].min())))
            x1 = min(width, int(math.ceil(allpts[:, 0].max())) + 1)
            y1 = min(height, int(math.ceil(allpts[:, 1].max())) + 1)
            if x1 <= x0 or y1 <= y0:
                continue
            mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
            offset = np.array([x0, y0], np.float64)
            for shape, poly in zip(layer.shapes, polys):
                fixed = np.round((poly - offset) * 16).astype(np.int32)
                if shape.convex:
                    cv2.fillConvexPoly(mask, fixed, shape.value, cv2.LINE_8, 4)
                else:
                    cv2.fillPoly(mask, [fixed], shape.value, cv2.LINE_8, 4)
        xs = np.arange(x0, x1, dtype=np.float64)
        ys = np.arange(y0, y1, dtype=np.float64)
        disp = plane.right(xs, ys) if right_view else plane.left(xs, ys)
        win = disp > zbuf[y0:y1, x0:x1]
        if mask is not None:
            win &= mask.astype(bool)
        if not win.any():
            continue
        patch = _sample_texture(layer.texture, plane, x0, y0, x1 - x0, y1 - y0, right_view)
        image[y0:y1, x0:x1][win] = patch[win]
        zbuf[y0:y1, x0:x1][win] = disp[win]
        ids[y0:y1, x0:x1][win] = layer_id
    return image, zbuf, ids


def _sample_texture(texture: Texture, plane: Plane, x0: int, y0: int, w: int, h: int,
                    right_view: bool) -> np.ndarray:
    """Sample a layer's texture on a view window through one affine warp."""
    offset = np.array([[1.0, 0.0, x0], [0.0, 1.0, y0], [0.0, 0.0, 1.0]])
    to_left = plane.right_to_left() @ offset if right_view else offset
    matrix = (texture.matrix @ to_left)[:2]
    patch = cv2.warpAffine(texture.image, matrix, (w, h),
                           flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                           borderMode=texture.border)
    patch = patch.reshape(h, w, 3).astype(np.float32)
    return (patch - 128.0) * texture.scale + texture.level


def occlusion(disp_l: np.ndarray, ids_l: np.ndarray, disp_r: np.ndarray,
              ids_r: np.ndarray) -> np.ndarray:
    """Left pixels that leave the right image or hide behind another, nearer layer."""
    height, width = disp_l.shape
    x_r = np.arange(width, dtype=np.float32)[None, :] - disp_l
    col = np.rint(x_r).astype(np.int64)
    outside = col < 0
    col = np.clip(col, 0, width - 1)
    rows = np.arange(height)[:, None]
    other = ids_r[rows, col] != ids_l
    nearer = disp_r[rows, col] > disp_l
    return outside | (other & nearer)
