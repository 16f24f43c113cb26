"""OpenCV line plots (reliability diagram, risk-coverage) as (H, W, 3) uint8 RGB images."""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np

_FONT = cv2.FONT_HERSHEY_SIMPLEX
_GRID = (225, 225, 225)
_TEXT = (30, 30, 30)
MODEL = (31, 119, 180)
ORACLE = (44, 160, 44)
RANDOM = (127, 127, 127)
GATE = (214, 39, 40)


@dataclass(frozen=True)
class _Axes:
    """A data rectangle mapped onto a pixel rectangle of an image."""

    image: np.ndarray
    origin: Tuple[int, int]  # pixel (x, y) of the lower-left corner
    size: Tuple[int, int]    # pixel width, height
    x_max: float
    y_max: float

    def point(self, x: float, y: float) -> Tuple[int, int]:
        px = self.origin[0] + x / self.x_max * self.size[0]
        py = self.origin[1] - min(y, self.y_max) / self.y_max * self.size[1]
        return int(round(px)), int(round(py))

    def frame(self, x_label: str, y_label: str, ticks: int = 5) -> None:
        for i in range(ticks + 1):
            x = self.x_max * i / ticks
            y = self.y_max * i / ticks
            cv2.line(self.image, self.point(x, 0), self.point(x, self.y_max), _GRID, 1)
            cv2.line(self.image, self.point(0, y), self.point(self.x_max, y), _GRID, 1)
            px, py = self.point(x, 0)
            _text(self.image, _tick(x), (px - 12, py + 18), 0.4)
            px, py = self.point(0, y)
            _text(self.image, _tick(y), (px - 42, py + 4), 0.4)
        cv2.rectangle(self.image, self.point(0, self.y_max), self.point(self.x_max, 0),
                      _TEXT, 1)
        x0, y0 = self.origin
        _text(self.image, x_label, (x0 + self.size[0] // 2 - 4 * len(x_label), y0 + 38), 0.45)
        _text(self.image, y_label, (8, y0 - self.size[1] - 14), 0.45)

    def polyline(self, xs: Sequence[float], ys: Sequence[float], colour, width: int = 2,
                 dashed: bool = False) -> None:
        points = [self.point(x, y) for x, y in zip(xs, ys)
                  if y is not None and math.isfinite(y)]
        for i, (a, b) in enumerate(zip(points[:-1], points[1:])):
            if not dashed or i % 2 == 0:
                cv2.line(self.image, a, b, colour, width, cv2.LINE_AA)


def _tick(value: float) -> str:
    return f'{value:.2f}'.rstrip('0').rstrip('.') if value else '0'


def _text(image: np.ndarray, text: str, at: Tuple[int, int], scale: float = 0.45,
          colour=_TEXT) -> None:
    cv2.putText(image, text, at, _FONT, scale, colour, 1, cv2.LINE_AA)


def _canvas(width: int, height: int, title: str) -> np.ndarray:
    image = np.full((height, width, 3), 255, np.uint8)
    _text(image, title, (10, 22), 0.5)
    return image


def _legend(image: np.ndarray, entries: List[Tuple[str, Any]], at: Tuple[int, int]) -> None:
    x, y = at
    for label, colour in entries:
        cv2.line(image, (x, y - 4), (x + 22, y - 4), colour, 2, cv2.LINE_AA)
        _text(image, label, (x + 28, y), 0.42)
        y += 18


def _count(n: int) -> str:
    return f'{n / 1e6:.1f}M' if n >= 1e6 else f'{n / 1e3:.0f}k' if n >= 1e3 else str(n)


def reliability_diagram(rows: Sequence[Dict[str, float]], title: str,
                        ece: Optional[float] = None, size: int = 460) -> np.ndarray:
    """Draw :func:`~.metrics.reliability_bins` ``rows``: predicted against observed rate."""
    width, height = size + 90, size + 120
    image = _canvas(width, height, title)
    top = max([r['predicted'] for r in rows] + [r['observed'] for r in rows] + [0.1])
    limit = min(1.0, math.ceil(top * 10 + 0.5) / 10)
    axes = _Axes(image, (62, size + 60), (size, size), limit, limit)
    axes.frame('predicted P(error)', 'observed error rate')
    axes.polyline([0, limit], [0, limit], RANDOM, 1, dashed=True)
    xs = [r['predicted'] for r in rows]
    ys = [r['observed'] for r in rows]
    axes.polyline(xs, ys, MODEL)
    last = None
    for row, x, y in zip(rows, xs, ys):
        centre = axes.point(x, y)
        cv2.circle(image, centre, 4, MODEL, -1, cv2.LINE_AA)
        if last is None or abs(centre[0] - last[0]) + abs(centre[1] - last[1]) > 24:
            _text(image, _count(row['count']), (centre[0] + 6, centre[1] + 14), 0.35, RANDOM)
            last = centre  # crowded bins near 0 share the first one's label
    label = 'bins (equal mass, pixel counts)'
    if ece is not None:
        label += f', ECE {ece:.3f}'
    _legend(image, [(label, MODEL), ('perfect calibration', RANDOM)],
            (62 + size // 3, size + 20))
    return image


def risk_coverage_plot(curves: Dict[str, List[float]], title: str,
                       gate: Sequence[Dict[str, Any]] = (), size: int = 460) -> np.ndarray:
    """Draw :func:`~.metrics.risk_coverage` ``curves`` and the error-rate ``gate`` points."""
    width, height = size + 90, size + 120
    image = _canvas(width, height, title)
    top = max(curves['random'][0], max(curves['model']), 0.02)
    limit = math.ceil(top * 1.1 * 20) / 20
    axes = _Axes(image, (62, size + 60), (size, size), 1.0, limit)
    axes.frame('kept fraction', 'bad rate of kept pixels')
    axes.polyline(curves['coverage'], curves['random'], RANDOM, 2, dashed=True)
    axes.polyline(curves['coverage'], curves['oracle'], ORACLE)
    axes.polyline(curves['coverage'], curves['model'], MODEL)
    entries = [('DR-Stereo uncertainty', MODEL), ('oracle', ORACLE), ('random', RANDOM)]
    for row in gate:
        if row.get('achieved') is None:
            continue
        centre = axes.point(row['kept'], row['achieved'])
        cv2.drawMarker(image, centre, GATE, cv2.MARKER_TILTED_CROSS, 10, 2)
        _text(image, f"{row['target']:.0%}", (centre[0] - 10, centre[1] - 8), 0.38, GATE)
    if gate:
        entries.append(('error-rate gate at its target', GATE))
    _legend(image, entries, (74, 60 + size // 3))
    return image
