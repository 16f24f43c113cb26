"""
Procedural stereo pairs with exact, occlusion-correct dense ground truth.

A scene is a stack of textured planar layers seen by a rectified camera pair: a
slanted background plane that covers the whole view plus several foreground objects
(polygons, ellipses, blobs, poles, wires, some with holes). Every layer carries an
affine disparity field ``d(x, y) = a + b*x + c*y`` in left-image coordinates and a
texture attached to its surface. A surface point seen at left pixel ``x`` appears at
``x_r = x - d(x, y)`` in the right image, so a right pixel maps back to
``x = (x_r + a + c*y) / (1 - b)``: an affine map. Both views therefore sample each
texture through a single affine warp (``cv2.warpAffine``) and the two views show the
same continuous texture at exactly corresponding points.

Visibility is resolved per pixel with a z-buffer on disparity (larger disparity is
nearer) in *both* views, which equals painter's order far to near and stays correct
for interpenetrating planes. The left ground truth is the front-most layer's ``d``;
a left pixel is occluded when it leaves the right image or when the right view shows
a different, nearer layer at its reprojection.

Textures are photographs shipped inside scikit-image (never its stereo pair) and
procedural patterns (multi-scale noise, stripes, checkerboards, flat and gradient
surfaces). Photometric augmentation differs between the views but never moves pixels,
so the ground truth stays exact and the pair stays rectified.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
from typing import Dict, List, Optional, Tuple

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

# Photographs of scikit-image's data module used as textures. The held-out
# stereo_motorcycle pair is deliberately absent.
PHOTO_TEXTURES = (
    'astronaut', 'brick', 'camera', 'cell', 'chelsea', 'clock', 'coffee', 'coins',
    'colorwheel', 'grass', 'gravel', 'hubble_deep_field', 'immunohistochemistry',
    'moon', 'page', 'retina', 'rocket', 'text',
)

_NOISE_BANK_SIZE = 16
_NOISE_BANK_SEED = 20240917
_TEXTURE_SIDE = 512
# Smallest disparity of any plane (keeps rounding from producing d < 0).
_MIN_DISPARITY = 0.05


@dataclass(frozen=True)
class SyntheticConfig:
    """
    Settings of the procedural stereo generator.

    :ivar height: image height in pixels.
    :ivar width: image width in pixels.
    :ivar max_disparity: largest disparity any sample may contain (pixels).
    :ivar typical_max_disparity: most samples draw their own maximum disparity in
        ``[0.15, 1] * typical_max_disparity``; the rest go up to ``max_disparity``.
    :ivar large_disparity_prob: probability that a sample's maximum is drawn from
        ``[typical_max_disparity, max_disparity]``.
    :ivar min_objects: fewest foreground objects per scene.
    :ivar max_objects: most foreground objects per scene.
    :ivar thin_object_prob: probability that an object is a pole/bar or a wire.
    :ivar hole_prob: probability that a solid object has a hole.
    :ivar max_slope: largest ``|b|`` (horizontal disparity gradient, px/px).
    :ivar max_vertical_slope: largest ``|c|`` (vertical disparity gradient, px/px).
    :ivar photo_texture_prob: probability that a layer is textured by a photograph.
    :ivar textureless_prob: probability of a flat or gradient (textureless) layer.
    :ivar repetitive_prob: probability of stripes or a checkerboard.
    :ivar augment: apply the photometric augmentation (off: augmented == clean).
    :ivar grayscale_prob: probability that both views are converted to gray.
    :ivar blur_prob: probability of a Gaussian blur (different sigma per view).
    :ivar max_blur_sigma: largest blur sigma (pixels).
    :ivar max_noise_std: largest Gaussian noise standard deviation (gray levels).
    :ivar asymmetry: strength of the per-view photometric differences (0 = equal).
    """

    height: int = 256
    width: int = 320
    max_disparity: float = 160.0
    typical_max_disparity: float = 100.0
    large_disparity_prob: float = 0.25
    min_objects: int = 4
    max_objects: int = 14
    thin_object_prob: float = 0.25
    hole_prob: float = 0.25
    max_slope: float = 0.15
    max_vertical_slope: float = 0.3
    photo_texture_prob: float = 0.55
    textureless_prob: float = 0.12
    repetitive_prob: float = 0.1
    augment: bool = True
    grayscale_prob: float = 0.1
    blur_prob: float = 0.3
    max_blur_sigma: float = 1.2
    max_noise_std: float = 5.0
    asymmetry: float = 1.0

    def __post_init__(self) -> None:
        """Validate the settings so that a bad config fails at construction."""
        if self.height < 8 or self.width < 8:
            msg = f'image size must be at least 8x8, got {self.height}x{self.width}'
            raise ValueError(msg)
        if not 1.0 <= self.max_disparity <= 4 * self.width:
            msg = f'max_disparity must be in [1, 4*width], got {self.max_disparity}'
            raise ValueError(msg)
        if self.typical_max_disparity <= 0:
            msg = f'typical_max_disparity must be > 0, got {self.typical_max_disparity}'
            raise ValueError(msg)
        if not 0 <= self.min_objects <= self.max_objects:
            msg = (f'need 0 <= min_objects <= max_objects, got {self.min_objects} and '
                   f'{self.max_objects}')
            raise ValueError(msg)
        if not 0.0 <= self.max_slope < 0.5:
            msg = f'max_slope must be in [0, 0.5), got {self.max_slope}'
            raise ValueError(msg)
        if self.max_vertical_slope < 0:
            msg = f'max_vertical_slope must be >= 0, got {self.max_vertical_slope}'
            raise ValueError(msg)
        for name in ('large_disparity_prob', 'thin_object_prob', 'hole_prob',
                     'photo_texture_prob', 'textureless_prob', 'repetitive_prob',
                     'grayscale_prob', 'blur_prob'):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                msg = f'{name} must be a probability in [0, 1], got {value}'
                raise ValueError(msg)
        texture_total = self.photo_texture_prob + self.textureless_prob + self.repetitive_prob
        if texture_total > 1.0:
            msg = ('photo_texture_prob + textureless_prob + repetitive_prob must be <= 1, '
                   f'got {texture_total}')
            raise ValueError(msg)
        if self.max_blur_sigma < 0 or self.max_noise_std < 0 or self.asymmetry < 0:
            msg = 'max_blur_sigma, max_noise_std and asymmetry must be >= 0'
            raise ValueError(msg)


@dataclass(frozen=True)
class SyntheticSample:
    """
    One rendered stereo pair (numpy, HWC).

    :ivar left_clean: (H, W, 3) uint8 left view before photometric augmentation.
    :ivar right_clean: (H, W, 3) uint8 right view before photometric augmentation.
    :ivar left: (H, W, 3) uint8 augmented left view.
    :ivar right: (H, W, 3) uint8 augmented right view.
    :ivar disparity: (H, W) float32 left-view disparity in pixels (>= 0).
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


@dataclass(frozen=True)
class _Plane:
    """Affine disparity field ``d = a + b*x + c*y`` in left-image coordinates."""

    a: float
    b: float
    c: float

    def left(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        return (self.a + self.b * xs[None, :] + self.c * ys[:, None]).astype(np.float32)

    def right(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        # d at the surface point seen at right pixel (x_r, y).
        d = (self.a + self.b * xs[None, :] + self.c * ys[:, None]) / (1.0 - self.b)
        return d.astype(np.float32)

    def to_right(self, points: np.ndarray) -> np.ndarray:
        x, y = points[:, 0], points[:, 1]
        x_r = (1.0 - self.b) * x - self.a - self.c * y
        return np.stack([x_r, y], axis=1)

    def right_to_left(self) -> np.ndarray:
        s = 1.0 / (1.0 - self.b)
        return np.array([[s, self.c * s, self.a * s], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class _Texture:
    """Texture image, the image->texture affine map and a pointwise colour map."""

    image: np.ndarray
    matrix: np.ndarray
    border: int
    scale: np.ndarray
    level: np.ndarray


@dataclass(frozen=True)
class _Shape:
    """Polygon in left-image coordinates filled with ``value`` (0 cuts a hole)."""

    points: np.ndarray
    value: int
    convex: bool = False


@dataclass(frozen=True)
class _Layer:
    plane: _Plane
    texture: _Texture
    shapes: Optional[Tuple[_Shape, ...]]  # None: the layer covers the whole view


def render_pair(rng: np.random.Generator, config: SyntheticConfig) -> SyntheticSample:
    """
    Render one random stereo pair with exact ground truth.

    :param rng: source of randomness; the result is a deterministic function of its
        state and ``config``.
    :param config: generator settings.
    :return: the clean and augmented views, left/right disparity and occlusion mask.
    """
    height, width = config.height, config.width
    sample_max = _sample_max_disparity(rng, config)
    layers = _make_scene(rng, config, sample_max)
    left, disp_l, ids_l = _render_view(layers, height, width, right_view=False)
    right, disp_r, ids_r = _render_view(layers, height, width, right_view=True)
    occluded = _occlusion(disp_l, ids_l, disp_r, ids_r)
    np.clip(disp_l, 0.0, sample_max, out=disp_l)  # float rounding only (< 1e-4 px)
    left_clean = _quantize(left)
    right_clean = _quantize(right)
    if config.augment:
        left_aug, right_aug = _augment(rng, config, left_clean, right_clean)
    else:
        left_aug, right_aug = left_clean.copy(), right_clean.copy()
    return SyntheticSample(left_clean, right_clean, left_aug, right_aug, disp_l, disp_r,
                           occluded, float(sample_max))


class SyntheticStereo(Dataset):
    """
    Map-style dataset of procedural stereo pairs, deterministic per (seed, index).

    Items are dicts of torch tensors: ``left``/``right`` float32 (3, H, W) in
    [0, 255] (augmented), ``disparity`` float32 (1, H, W) left-view pixels,
    ``valid`` bool (1, H, W) (ground truth defined: every pixel, occluded ones
    included) and ``occluded`` bool (1, H, W).

    :param config: generator settings.
    :param length: number of items.
    :param seed: dataset seed; use different seeds for training and validation.
    """

    def __init__(self, config: SyntheticConfig = SyntheticConfig(), *,
                 length: int = 100_000, seed: int = 0) -> None:
        """Store the settings; textures load lazily on the first item."""
        if length < 1:
            msg = f'length must be >= 1, got {length}'
            raise ValueError(msg)
        if seed < 0:
            msg = f'seed must be >= 0, got {seed}'
            raise ValueError(msg)
        self.config = config
        self.length = int(length)
        self.seed = int(seed)

    def __len__(self) -> int:
        """Return the number of items."""
        return self.length

    def sample(self, index: int) -> SyntheticSample:
        """
        Render item ``index`` as numpy arrays.

        :param index: item index in ``[0, len)``.
        :raises IndexError: when the index is out of range.
        """
        index = int(index)
        if not 0 <= index < self.length:
            msg = f'index {index} out of range for a dataset of length {self.length}'
            raise IndexError(msg)
        rng = np.random.default_rng([self.seed, index])
        return render_pair(rng, self.config)

    def __getitem__(self, index: int) -> Dict[str, torch.Tensor]:
        """Render item ``index`` as a dict of tensors (see the class docstring)."""
        s = self.sample(index)
        disparity = torch.from_numpy(s.disparity)[None]
        return {
            'left': torch.from_numpy(s.left.transpose(2, 0, 1).astype(np.float32)),
            'right': torch.from_numpy(s.right.transpose(2, 0, 1).astype(np.float32)),
            'disparity': disparity,
            'valid': torch.isfinite(disparity),
            'occluded': torch.from_numpy(s.occluded)[None],
        }


# --------------------------------------------------------------------------- scene


def _sample_max_disparity(rng: np.random.Generator, cfg: SyntheticConfig) -> float:
    top = cfg.max_disparity
    typical = min(cfg.typical_max_disparity, top)
    if top > typical and rng.random() < cfg.large_disparity_prob:
        return float(rng.uniform(typical, top))
    return float(rng.uniform(0.15 * typical, typical))


def _fit_plane(centre_d: float, b: float, c: float, box: Tuple[float, float, float, float],
               low: float, high: float) -> _Plane:
    """Plane through ``centre_d`` at the box centre, squeezed to stay in [low, high]."""
    x0, y0, x1, y1 = box
    half_span = abs(b) * (x1 - x0) / 2 + abs(c) * (y1 - y0) / 2
    allowed = max(0.0, (high - low) / 2)
    if half_span > allowed:
        shrink = allowed / half_span
        b, c, half_span = b * shrink, c * shrink, allowed
    centre_d = min(max(centre_d, low + half_span), high - half_span)
    xc, yc = (x0 + x1) / 2, (y0 + y1) / 2
    return _Plane(centre_d - b * xc - c * yc, b, c)


def _make_scene(rng: np.random.Generator, cfg: SyntheticConfig,
                sample_max: float) -> List[_Layer]:
    h, w = cfg.height, cfg.width
    bg_plane = _fit_plane(
        centre_d=sample_max * rng.uniform(0.0, 0.35),
        b=rng.uniform(-cfg.max_slope, cfg.max_slope),
        c=rng.uniform(-0.3, 1.0) * cfg.max_vertical_slope,
        box=(0.0, 0.0, w - 1.0, h - 1.0), low=_MIN_DISPARITY, high=sample_max)
    layers = [_Layer(bg_plane, _random_texture(rng, cfg, (h, w), background=True), None)]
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
        layers.append(_Layer(plane, _random_texture(rng, cfg, size, background=False),
                             tuple(shapes)))
    return layers


def _random_shapes(rng: np.random.Generator, cfg: SyntheticConfig) -> List[_Shape]:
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
    shapes = [_Shape(outer, 1)]
    if rng.random() < cfg.hole_prob and radius > 6:
        hx = cx + rng.uniform(-0.3, 0.3) * radius
        hy = cy + rng.uniform(-0.3, 0.3) * radius
        inner_r = radius * rng.uniform(0.2, 0.5)
        inner = _ellipse(rng, hx, hy, inner_r) if rng.random() < 0.5 else \
            _star_polygon(rng, hx, hy, inner_r)
        shapes.append(_Shape(inner, 0))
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


def _bar(rng: np.random.Generator, cx: float, cy: float, side: int) -> _Shape:
    length = side * rng.uniform(0.3, 1.3)
    thickness = rng.uniform(1.5, max(2.0, 0.05 * side))
    # Mostly upright poles, some at any angle.
    theta = np.pi / 2 + rng.normal(0, 0.25) if rng.random() < 0.6 else rng.uniform(0, np.pi)
    ux, uy = math.cos(theta), math.sin(theta)
    nx, ny = -uy, ux
    hl, ht = length / 2, thickness / 2
    pts = np.array([[cx + sx * hl * ux + st * ht * nx, cy + sx * hl * uy + st * ht * ny]
                    for sx, st in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    return _Shape(pts, 1, convex=True)


def _wire(rng: np.random.Generator, h: int, w: int) -> List[_Shape]:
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
        shapes.append(_Shape(np.array([q0 - n, q1 - n, q1 + n, q0 + n]), 1, convex=True))
    return shapes


# ------------------------------------------------------------------------ textures


@functools.lru_cache(maxsize=1)
def _photo_bank() -> Tuple[Tuple[np.ndarray, np.ndarray], ...]:
    """Load the scikit-image photographs once per process (full and half size)."""
    from skimage import data as skdata  # imported lazily: only the generator needs it

    bank = []
    for name in PHOTO_TEXTURES:
        image = np.asarray(getattr(skdata, name)())
        if image.ndim == 2:
            image = np.repeat(image[..., None], 3, axis=2)
        image = np.ascontiguousarray(image[..., :3])
        if image.dtype != np.uint8:
            image = (255 * (image > 0)).astype(np.uint8) if image.dtype == bool else \
                np.clip(image, 0, 255).astype(np.uint8)
        side = max(image.shape[:2])
        if side > _TEXTURE_SIDE:
            factor = _TEXTURE_SIDE / side
            size = (round(image.shape[1] * factor), round(image.shape[0] * factor))
            image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        bank.append((image, cv2.pyrDown(image)))
    return tuple(bank)


@functools.lru_cache(maxsize=1)
def _noise_bank() -> Tuple[np.ndarray, ...]:
    """Multi-scale (1/f-like) noise textures, generated once with a fixed seed."""
    rng = np.random.default_rng(_NOISE_BANK_SEED)
    side = 256
    bank = []
    for i in range(_NOISE_BANK_SIZE):
        beta = rng.uniform(0.4, 1.3)
        channels = 3 if i % 2 else 1
        total = np.zeros((side, side, channels), np.float32)
        for octave in range(7):
            cells = 2 ** (octave + 1)
            grid = rng.standard_normal((cells, cells, channels)).astype(np.float32)
            up = cv2.resize(grid, (side, side), interpolation=cv2.INTER_CUBIC)
            total += up.reshape(side, side, channels) * 2.0 ** (-octave * beta)
        total -= total.min()
        total *= 255.0 / max(float(total.max()), 1e-6)
        if channels == 1:
            total = np.repeat(total, 3, axis=2)
        bank.append(total.astype(np.uint8))
    return tuple(bank)


def _random_texture(rng: np.random.Generator, cfg: SyntheticConfig, size: Tuple[int, int],
                    *, background: bool) -> _Texture:
    u = rng.random()
    contrast = rng.uniform(0.5, 1.3)
    if u < cfg.photo_texture_prob:
        full, half = _photo_bank()[int(rng.integers(len(PHOTO_TEXTURES)))]
        scale = math.exp(rng.uniform(math.log(0.4), math.log(2.5)))
        image = full
        if scale > 1.4:  # pre-filtered level instead of aliased minification
            image, scale = half, scale / 2
        border = cv2.BORDER_REFLECT101
    elif u < cfg.photo_texture_prob + cfg.textureless_prob:
        image = rng.integers(0, 256, (2, 2, 3), dtype=np.uint8)
        scale = 1.0 / max(size[0], size[1], 1) * rng.uniform(0.2, 1.5)
        contrast = rng.uniform(0.0, 0.5)
        border = cv2.BORDER_REPLICATE
    elif u < cfg.photo_texture_prob + cfg.textureless_prob + cfg.repetitive_prob:
        image = _periodic_tile(rng)
        scale = rng.uniform(0.7, 1.3)
        border = cv2.BORDER_WRAP
    else:
        bank = _noise_bank()
        image = bank[int(rng.integers(len(bank)))]
        scale = math.exp(rng.uniform(math.log(0.5), math.log(1.5)))
        border = cv2.BORDER_REFLECT101
    if rng.random() < (0.05 if background else 0.12):
        contrast *= rng.uniform(0.03, 0.2)  # nearly textureless surface
    theta = rng.uniform(-np.pi, np.pi) if rng.random() < 0.5 else rng.normal(0, 0.2)
    aspect = math.exp(rng.normal(0, 0.15))
    ct, st = math.cos(theta) * scale, math.sin(theta) * scale
    tex_h, tex_w = image.shape[:2]
    matrix = np.array([[ct * aspect, -st * aspect, rng.uniform(0, tex_w)],
                       [st / aspect, ct / aspect, rng.uniform(0, tex_h)],
                       [0.0, 0.0, 1.0]])
    gain = rng.uniform(0.6, 1.4, 3) if rng.random() < 0.7 else np.full(3, rng.uniform(0.7, 1.3))
    level = rng.uniform(50, 205, 3) if rng.random() < 0.6 else np.full(3, rng.uniform(40, 215))
    return _Texture(image, matrix, border, (contrast * gain).astype(np.float32),
                    level.astype(np.float32))


def _periodic_tile(rng: np.random.Generator) -> np.ndarray:
    """One period of stripes or a checkerboard (tiled by BORDER_WRAP)."""
    period = int(rng.integers(3, 25))
    colours = rng.integers(0, 256, (2, 3)).astype(np.float32)
    coords = (np.arange(2 * period) + 0.5) / period
    if rng.random() < 0.5:
        profile = 0.5 + 0.5 * np.sin(np.pi * coords)  # smooth stripes
        weights = np.broadcast_to(profile[None, :], (2 * period, 2 * period))
    else:
        cells = np.floor(coords).astype(int) % 2
        if rng.random() < 0.5:
            weights = np.broadcast_to(cells[None, :], (2 * period, 2 * period))
        else:
            weights = cells[None, :] ^ cells[:, None]
    weights = np.asarray(weights, np.float32)[..., None]
    tile = colours[0] * (1 - weights) + colours[1] * weights
    return tile.astype(np.uint8)


# ----------------------------------------------------------------------- rendering


def _render_view(layers: List[_Layer], height: int, width: int, *,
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


def _sample_texture(texture: _Texture, plane: _Plane, x0: int, y0: int, w: int, h: int,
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


def _occlusion(disp_l: np.ndarray, ids_l: np.ndarray, disp_r: np.ndarray,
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


def _quantize(image: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


# -------------------------------------------------------------------- augmentation


def _augment(rng: np.random.Generator, cfg: SyntheticConfig, left: np.ndarray,
             right: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Asymmetric photometric changes, blur and noise; geometry is untouched."""
    gray = rng.random() < cfg.grayscale_prob
    if gray:
        left = cv2.cvtColor(cv2.cvtColor(left, cv2.COLOR_RGB2GRAY), cv2.COLOR_GRAY2RGB)
        right = cv2.cvtColor(cv2.cvtColor(right, cv2.COLOR_RGB2GRAY), cv2.COLOR_GRAY2RGB)
    base_gamma = math.exp(rng.uniform(-0.3, 0.3))
    base_contrast = rng.uniform(0.75, 1.25)
    base_brightness = rng.uniform(-25, 25)
    base_gain = rng.uniform(0.85, 1.15, 3)
    blur = rng.random() < cfg.blur_prob
    a = cfg.asymmetry
    out = []
    for image in (left, right):
        gamma = base_gamma * math.exp(a * rng.uniform(-0.1, 0.1))
        contrast = base_contrast * (1 + a * rng.uniform(-0.1, 0.1))
        brightness = base_brightness + a * rng.uniform(-10, 10)
        gain = base_gain * (1 + a * rng.uniform(-0.05, 0.05, 3))
        if gray:
            gain = np.full(3, gain.mean())
        levels = 255.0 * (np.arange(256) / 255.0) ** gamma
        levels = (levels - 128.0) * contrast + 128.0 + brightness
        lut = np.clip(np.rint(levels[:, None] * gain[None, :]), 0, 255).astype(np.uint8)
        image = cv2.LUT(image, lut.reshape(256, 1, 3))
        if blur and cfg.max_blur_sigma > 0:
            sigma = rng.uniform(0.2, 1.0) * cfg.max_blur_sigma
            image = cv2.GaussianBlur(image, (0, 0), sigma)
        std = rng.uniform(0, cfg.max_noise_std)
        if std > 0:
            noise = rng.standard_normal(image.shape, dtype=np.float32) * std
            image = _quantize(image.astype(np.float32) + noise)
        out.append(image)
    return out[0], out[1]
