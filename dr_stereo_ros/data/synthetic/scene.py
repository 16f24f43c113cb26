"""Scenes: a slanted background plane and foreground objects, each an affine disparity plane."""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import List, Optional, Tuple

import numpy as np

from .config import SyntheticConfig
from .texture import random_texture, Texture


# Smallest disparity of any plane (keeps rounding from producing d < 0).
_MIN_DISPARITY = 0.05


@dataclass(frozen=True)
class Plane:
    """Affine disparity field ``d = a + b*x + c*y`` in left-image coordinates."""

    a: float
    b: float
    c: float

    def left(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Return d on the left-view grid ``ys`` x ``xs`` (float32)."""
        return (self.a + self.b * xs[None, :] + self.c * ys[:, None]).astype(np.float32)

    def right(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Return d at the surface point seen at each right pixel (x_r, y) of the grid."""
        d = (self.a + self.b * xs[None, :] + self.c * ys[:, None]) / (1.0 - self.b)
        return d.astype(np.float32)

    def to_right(self, points: np.ndarray) -> np.ndarray:
        """Return the right-view positions of (N, 2) left-view points on the plane."""
        x, y = points[:, 0], points[:, 1]
        x_r = (1.0 - self.b) * x - self.a - self.c * y
        return np.stack([x_r, y], axis=1)

    def right_to_left(self) -> np.ndarray:
        """Return the 3x3 affine map from right-view to left-view pixel coordinates."""
        s = 1.0 / (1.0 - self.b)
        return np.array([[s, self.c * s, self.a * s], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Shape:
    """Polygon in left-image coordinates filled with ``value`` (0 cuts a hole)."""

    points: np.ndarray
    value: int
    convex: bool = False


@dataclass(frozen=True)
class Layer:
    """One planar surface of a scene: its disparity plane, texture and outline."""

    plane: Plane
    texture: Texture
    shapes: Optional[Tuple[Shape, ...]]  # None: the layer covers the whole view


def sample_max_disparity(rng: np.random.Generator, cfg: SyntheticConfig) -> float:
    """Draw the largest disparity of one sample (mostly typical, sometimes large)."""
    top = cfg.max_disparity
    typical = min(cfg.typical_max_disparity, top)
    if top > typical and rng.random() < cfg.large_disparity_prob:
        return float(rng.uniform(typical, top))
    return float(rng.uniform(0.15 * typical, typical))


def _fit_plane(centre_d: float, b: float, c: float, box: Tuple[float, float, float, float],
               low: float, high: float) -> Plane:
    """Plane through ``centre_d`` at the box centre, squeezed to stay in [low, high]."""
    x0, y0, x1, y1 = box
    half_span = abs(b) * (x1 - x0) / 2 + abs(c) * (y1 - y0) / 2
    allowed = max(0.0, (high - low) / 2)
    if half_span > allowed:
        shrink = allowed / half_span
        b, c, half_span = b * shrink, c * shrink, allowed
    centre_d = min(max(centre_d, low + half_span), high - half_span)
    xc, yc = (x0 + x1) / 2, (y0 + y1) / 2
    return Plane(centre_d - b * xc - c * yc, b, c)


def make_scene(rng: np.random.Generator, cfg: SyntheticConfig,
               sample_max: float) -> List[Layer]:
    """Draw a background layer and the foreground objects, far to near."""
    h, w = cfg.height, cfg.width
    bg_plane = _fit_plane(
        centre_d=sample_max * rng.uniform(0.0, 0.35),
        b=rng.uniform(-cfg.max_slope, cfg.max_slope),
        c=rng.uniform(-0.3, 1.0) * cfg.max_vertical_slope,
        box=(0.0, 0.0, w - 1.0, h - 1.0), low=_MIN_DISPARITY, high=sample_max)
    layers = [Layer(bg_plane, random_texture(rng, cfg, (h, w), background=True), None)]
    count = int(rng.integers(cfg.min_objects, cfg.max_objects + 1))
    for _ in range(count):
        shapes = _random_shapes(rng, cfg)
        pts = np.concatenate([s.points for s in shapes])
        box = (float(pts[:, 0].min()), float(pts[:, 1].min()),
               float(pts[:, 0].max()), float(pts[:, 1].max()))
        xc, yc = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
        behind = bg_plane.a + bg_plane.b * xc + bg_plane.c * yc
        behind = min(max(behind, 0.0), sample_max)
        centre_d = behind + (sample_max - behind) * rng.uniform() ** 0.8
        scale = rng.uniform()
        plane = _fit_plane(centre_d,
                           b=rng.uniform(-cfg.max_slope, cfg.max_slope) * scale,
                           c=rng.uniform(-cfg.max_vertical_slope,
                                         cfg.max_vertical_slope) * 0.5 * scale,
                           box=box, low=_MIN_DISPARITY, high=sample_max)
        size = (int(box[3] - box[1]) + 2, int(box[2] - box[0]) + 2)
        layers.append(Layer(plane, random_texture(rng, cfg, size, background=False),
                            tuple(shapes)))
    return layers


def _random_shapes(rng: np.random.Generator, cfg: SyntheticConfig) -> List[Shape]:
    h, w = cfg.height, cfg.width
    side = min(h, w)
    cx = rng.uniform(-0.1 * w, 1.15 * w)
    cy = rng.uniform(-0.1 * h, 1.1 * h)
    if rng.random() < cfg.thin_object_prob:
        if rng.random() < 0.5:
            return [_bar(rng, cx, cy, side)]
        return _wire(rng, h, w)
    radius = side * math.exp(rng.uniform(math.log(0.06), math.log(0.35)))
    kind = rng.integers(3)
    if kind == 0:
        outer = _ellipse(rng, cx, cy, radius)
    elif kind == 1:
        outer = _star_polygon(rng, cx, cy, radius)
    else:
        outer = _blob(rng, cx, cy, radius)
    shapes = [Shape(outer, 1)]
    if rng.random() < cfg.hole_prob and radius > 6:
        hx = cx + rng.uniform(-0.3, 0.3) * radius
        hy = cy + rng.uniform(-0.3, 0.3) * radius
        inner_r = radius * rng.uniform(0.2, 0.5)
        inner = _ellipse(rng, hx, hy, inner_r) if rng.random() < 0.5 else \
            _star_polygon(rng, hx, hy, inner_r)
        shapes.append(Shape(inner, 0))
    return shapes


def _ellipse(rng: np.random.Generator, cx: float, cy: float, r: float) -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, 48, endpoint=False)
    rx, ry = r, r * rng.uniform(0.35, 1.0)
    theta = rng.uniform(0, np.pi)
    x, y = rx * np.cos(t), ry * np.sin(t)
    ct, st = math.cos(theta), math.sin(theta)
    return np.stack([cx + ct * x - st * y, cy + st * x + ct * y], axis=1)


def _star_polygon(rng: np.random.Generator, cx: float, cy: float, r: float) -> np.ndarray:
    n = int(rng.integers(3, 11))
    t = np.sort(rng.uniform(0, 2 * np.pi, n))
    radii = r * rng.uniform(0.45, 1.0, n)
    return np.stack([cx + radii * np.cos(t), cy + radii * np.sin(t)], axis=1)


def _blob(rng: np.random.Generator, cx: float, cy: float, r: float) -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    radii = np.ones_like(t)
    for k in range(2, 6):
        radii += rng.uniform(0, 0.3 / k) * np.cos(k * t + rng.uniform(0, 2 * np.pi))
    radii *= r
    return np.stack([cx + radii * np.cos(t), cy + radii * np.sin(t)], axis=1)


def _bar(rng: np.random.Generator, cx: float, cy: float, side: int) -> Shape:
    length = side * rng.uniform(0.3, 1.3)
    thickness = rng.uniform(1.5, max(2.0, 0.05 * side))
    # Mostly upright poles, some at any angle.
    theta = np.pi / 2 + rng.normal(0, 0.25) if rng.random() < 0.6 else rng.uniform(0, np.pi)
    ux, uy = math.cos(theta), math.sin(theta)
    nx, ny = -uy, ux
    hl, ht = length / 2, thickness / 2
    pts = np.array([[cx + sx * hl * ux + st * ht * nx, cy + sx * hl * uy + st * ht * ny]
                    for sx, st in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    return Shape(pts, 1, convex=True)


def _wire(rng: np.random.Generator, h: int, w: int) -> List[Shape]:
    """Sagging cable (quadratic Bezier) as a strip of thin convex quads."""
    p0 = np.array([rng.uniform(-0.2, 0.5) * w, rng.uniform(0, h)])
    p2 = np.array([rng.uniform(0.5, 1.3) * w, rng.uniform(0, h)])
    if rng.random() < 0.3:  # steep cable
        p0 = np.array([rng.uniform(0, w), rng.uniform(-0.2, 0.3) * h])
        p2 = np.array([rng.uniform(0, w), rng.uniform(0.7, 1.2) * h])
    p1 = (p0 + p2) / 2 + rng.normal(0, 0.15, 2) * np.array([w, h])
    t = np.linspace(0, 1, 17)[:, None]
    curve = (1 - t) ** 2 * p0 + 2 * (1 - t) * t * p1 + t ** 2 * p2
    half = rng.uniform(0.5, 1.6)
    shapes = []
    for q0, q1 in zip(curve[:-1], curve[1:]):
        direction = q1 - q0
        norm = np.hypot(*direction)
        if norm < 1e-6:
            continue
        n = np.array([-direction[1], direction[0]]) / norm * half
        shapes.append(Shape(np.array([q0 - n, q1 - n, q1 + n, q0 + n]), 1, convex=True))
    return shapes
