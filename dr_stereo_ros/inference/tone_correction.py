"""``ToneCorrection``: per-channel lookup tables that give both cameras of a rig one tone."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

METADATA_KEY = 'tone_correction'
TONE_FORMAT = 'dr_stereo_ros/tone_correction'
TONE_VERSION = 1
LEVELS = 256
Tables = Tuple[Tuple[int, ...], Tuple[int, ...], Tuple[int, ...]]
_SIDES = ('left', 'right')


class ToneCorrectionError(ValueError):
    """A stored tone correction is malformed (says which field and why)."""


def _check_tables(name: str, tables: Any) -> None:
    try:
        table = np.asarray(tables)
    except ValueError:  # ragged rows
        table = np.zeros(0)
    if table.shape != (3, LEVELS):
        msg = (f'the {name} tone correction needs 3 lookup tables of {LEVELS} values '
               f'(R, G, B), got shape {table.shape}')
        raise ToneCorrectionError(msg)
    if not np.issubdtype(table.dtype, np.integer) or table.min() < 0 or \
            table.max() > LEVELS - 1:
        msg = f'{name} tone lookup values must be integers in 0-{LEVELS - 1}'
        raise ToneCorrectionError(msg)
    falls = np.any(np.diff(table, axis=1) < 0, axis=1)
    if falls.any():
        msg = (f'{name} tone lookup table {"RGB"[int(np.argmax(falls))]} decreases '
               'somewhere; a tone correction must keep the order of intensities')
        raise ToneCorrectionError(msg)


def _as_tables(values: Any) -> Tables:
    table = np.clip(np.rint(np.asarray(values, np.float64)), 0, LEVELS - 1).astype(int)
    return tuple(tuple(int(v) for v in row) for row in table)  # type: ignore[return-value]


def _level(value: Any) -> int:
    """Return ``value`` if it is an int (not a bool); raise TypeError otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        msg = f'not an int: {value!r}'
        raise TypeError(msg)
    return int(value)


def _lookup(table: np.ndarray, image: np.ndarray) -> np.ndarray:
    if image.dtype != np.uint8:
        msg = f'the tone correction takes uint8 images, got {image.dtype}'
        raise ValueError(msg)
    if image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 1):
        mono = np.rint(table.astype(np.float64).mean(axis=0)).astype(np.uint8)
        return mono[image]
    if image.ndim == 3 and image.shape[2] == 3:
        out = np.empty_like(image)
        for channel in range(3):
            out[..., channel] = table[channel][image[..., channel]]
        return out
    msg = f'the tone correction takes (H, W[, 1 or 3]) images, got shape {image.shape}'
    raise ValueError(msg)


@dataclass(frozen=True)
class ToneCorrection:
    """
    Non-decreasing 0-255 lookup tables (R, G, B) for each view.

    :ivar left: three tuples of 256 ints for the left image.
    :ivar right: the same for the right image.
    :ivar fitted_on: free-form description of the fit.
    """

    left: Tables
    right: Tables
    fitted_on: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Check the tables; raise :class:`ToneCorrectionError` saying what is wrong."""
        _check_tables('left', self.left)
        _check_tables('right', self.right)

    @classmethod
    def from_tables(cls, left: Sequence[Sequence[float]], right: Sequence[Sequence[float]],
                    fitted_on: Optional[Mapping[str, Any]] = None) -> 'ToneCorrection':
        """Return a correction from two sets of three 256-value tables (rounded, clipped)."""
        return cls(_as_tables(left), _as_tables(right), dict(fitted_on or {}))

    @classmethod
    def meeting_halfway(cls, right_to_left: np.ndarray,
                        fitted_on: Optional[Mapping[str, Any]] = None) -> 'ToneCorrection':
        """Return the correction taking both views half-way along (3, 256) ``right_to_left``."""
        forward = np.asarray(right_to_left, np.float64)
        if forward.shape != (3, LEVELS):
            msg = f'right_to_left must be (3, {LEVELS}) tables, got {forward.shape}'
            raise ToneCorrectionError(msg)
        levels = np.arange(LEVELS, dtype=np.float64)
        forward = np.maximum.accumulate(forward, axis=1)
        # Inverse of each table; the tiny ramp breaks ties where a table is flat.
        inverse = np.stack([np.interp(levels, row + 1e-6 * levels, levels) for row in forward])
        return cls.from_tables((levels + inverse) / 2.0, (levels + forward) / 2.0, fitted_on)

    @classmethod
    def identity(cls) -> 'ToneCorrection':
        """Return the correction that changes nothing."""
        levels = [np.arange(LEVELS)] * 3
        return cls.from_tables(levels, levels, {'method': 'identity'})

    def table(self, side: str) -> np.ndarray:
        """Return the ``'left'`` or ``'right'`` tables as a (3, 256) uint8 array."""
        if side not in _SIDES:
            msg = f"side must be 'left' or 'right', got {side!r}"
            raise ValueError(msg)
        return np.asarray(getattr(self, side), np.uint8)

    @property
    def is_identity(self) -> bool:
        """Whether the correction changes no value."""
        return self.largest_change() == 0

    def apply(self, left: np.ndarray, right: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Return the pair in the common tone; uint8 (H, W[, 1 or 3]) images, else ValueError."""
        return _lookup(self.table('left'), left), _lookup(self.table('right'), right)

    def largest_change(self) -> int:
        """Return the largest change of any value in either view (0 for the identity)."""
        levels = np.arange(LEVELS)[None]
        return int(max(np.abs(self.table(side).astype(int) - levels).max()
                       for side in _SIDES))

    def to_metadata(self) -> Dict[str, Any]:
        """Return the versioned metadata entry: format, version, left, right, fitted_on."""
        return {'format': TONE_FORMAT, 'version': TONE_VERSION,
                'left': [list(row) for row in self.left],
                'right': [list(row) for row in self.right],
                'fitted_on': dict(self.fitted_on)}

    @classmethod
    def from_metadata(cls, metadata: Mapping[str, Any]) -> Optional['ToneCorrection']:
        """Return the metadata's correction or None; ToneCorrectionError if malformed."""
        entry = metadata.get(METADATA_KEY)
        if entry is None:
            return None
        if not isinstance(entry, Mapping) or entry.get('format') != TONE_FORMAT:
            msg = f'metadata[{METADATA_KEY!r}] is not a {TONE_FORMAT} entry'
            raise ToneCorrectionError(msg)
        if entry.get('version') != TONE_VERSION:
            msg = (f'metadata[{METADATA_KEY!r}] has version {entry.get("version")!r}; this '
                   f'dr_stereo_ros reads version {TONE_VERSION}')
            raise ToneCorrectionError(msg)
        try:
            sides = [tuple(tuple(_level(v) for v in row) for row in entry[side])
                     for side in _SIDES]
        except (KeyError, TypeError, ValueError) as exc:
            msg = (f"metadata[{METADATA_KEY!r}]['left'] and ['right'] must each be three "
                   'lists of ints')
            raise ToneCorrectionError(msg) from exc
        fitted_on = entry.get('fitted_on') or {}
        if not isinstance(fitted_on, Mapping):
            msg = f"metadata[{METADATA_KEY!r}]['fitted_on'] must be a dict"
            raise ToneCorrectionError(msg)
        return cls(sides[0], sides[1], dict(fitted_on))  # type: ignore[arg-type]

    def describe(self) -> str:
        """Return a one-line summary (for logs)."""
        return f'tone correction of both views (largest change {self.largest_change()} levels)'
