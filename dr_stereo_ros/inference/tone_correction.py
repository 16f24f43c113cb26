"""
``ToneCorrection``: a per-channel intensity map that makes the right camera look like the left.

Two cameras of a stereo rig rarely record the same surface with the same values:
their exposure, gain, white balance and tone curve differ unless they are matched
in hardware. The network was trained on pairs whose views differ only a little, so
a large difference costs accuracy everywhere. ``dr-stereo-adapt`` fits this map
from a recording (no ground truth), and a checkpoint carries it in its metadata
under :data:`METADATA_KEY` as a small versioned dict::

    {'format': 'dr_stereo_ros/right_tone_correction', 'version': 1,
     'lut': [[256 ints: R], [256 ints: G], [256 ints: B]],
     'fitted_on': {...}}   # free-form: frames, rounds, pixels used

Each lookup table maps a right-image value (0-255) of its channel to the value the
left camera would have recorded, never decreases, and stays in 0-255.
:class:`~dr_stereo_ros.inference.StereoEstimator` applies it to every right image
before the network, so the node, replay and batch all see corrected pairs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

METADATA_KEY = 'right_tone_correction'
TONE_FORMAT = 'dr_stereo_ros/right_tone_correction'
TONE_VERSION = 1
LEVELS = 256


class ToneCorrectionError(ValueError):
    """A stored tone correction is malformed (says which field and why)."""


@dataclass(frozen=True)
class ToneCorrection:
    """
    Monotone lookup tables (R, G, B) from the right camera's values to the left's.

    :ivar lut: three tuples of 256 non-decreasing ints in 0-255, one per channel.
    :ivar fitted_on: how it was fitted (for ``describe()`` and people, not for the map).
    """

    lut: Tuple[Tuple[int, ...], Tuple[int, ...], Tuple[int, ...]]
    fitted_on: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Check the tables; raise :class:`ToneCorrectionError` saying what is wrong."""
        try:
            table = np.asarray(self.lut)
        except ValueError:  # ragged rows
            table = np.zeros(0)
        if table.shape != (3, LEVELS):
            msg = (f'a tone correction needs 3 lookup tables of {LEVELS} values (R, G, B), '
                   f'got shape {table.shape}')
            raise ToneCorrectionError(msg)
        if not np.issubdtype(table.dtype, np.integer) or table.min() < 0 or \
                table.max() > LEVELS - 1:
            msg = f'tone lookup values must be integers in 0-{LEVELS - 1}'
            raise ToneCorrectionError(msg)
        if np.any(np.diff(table, axis=1) < 0):
            channel = int(np.argmax(np.any(np.diff(table, axis=1) < 0, axis=1)))
            msg = (f'tone lookup table {"RGB"[channel]} decreases somewhere; a tone '
                   'correction must keep the order of intensities')
            raise ToneCorrectionError(msg)

    @classmethod
    def from_tables(cls, tables: Sequence[Sequence[float]],
                    fitted_on: Optional[Mapping[str, Any]] = None) -> 'ToneCorrection':
        """Return a correction from three tables of 256 values (rounded, clipped)."""
        table = np.clip(np.rint(np.asarray(tables, np.float64)), 0, LEVELS - 1).astype(int)
        return cls(tuple(tuple(int(v) for v in row) for row in table),  # type: ignore[arg-type]
                   dict(fitted_on or {}))

    @classmethod
    def identity(cls) -> 'ToneCorrection':
        """Return the correction that changes nothing."""
        return cls.from_tables([np.arange(LEVELS)] * 3, {'method': 'identity'})

    @property
    def table(self) -> np.ndarray:
        """Return the tables as a (3, 256) uint8 array."""
        return np.asarray(self.lut, np.uint8)

    @property
    def is_identity(self) -> bool:
        """Whether the correction changes no value."""
        return bool(np.all(self.table == np.arange(LEVELS, dtype=np.uint8)[None]))

    def apply(self, image: np.ndarray) -> np.ndarray:
        """
        Return the right image as the left camera would have recorded it.

        :param image: (H, W, 3) uint8 RGB, or (H, W) / (H, W, 1) uint8 mono. A mono
            image takes the mean of the three tables (they agree when the correction
            was fitted on mono frames).
        :raises ValueError: for other shapes or dtypes.
        """
        if image.dtype != np.uint8:
            msg = f'the tone correction takes uint8 images, got {image.dtype}'
            raise ValueError(msg)
        table = self.table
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

    def then(self, other: 'ToneCorrection') -> 'ToneCorrection':
        """Return the correction that applies ``self`` and then ``other``."""
        first, second = self.table, other.table
        tables = [second[c][first[c]] for c in range(3)]
        return ToneCorrection.from_tables(tables, dict(other.fitted_on))

    def largest_change(self) -> int:
        """Return the largest change of any value (0 for the identity)."""
        return int(np.abs(self.table.astype(int) - np.arange(LEVELS)[None]).max())

    def to_metadata(self) -> Dict[str, Any]:
        """Return the versioned dict stored in checkpoint metadata."""
        return {'format': TONE_FORMAT, 'version': TONE_VERSION,
                'lut': [list(row) for row in self.lut], 'fitted_on': dict(self.fitted_on)}

    @classmethod
    def from_metadata(cls, metadata: Mapping[str, Any]) -> Optional['ToneCorrection']:
        """
        Return the correction a checkpoint's metadata carries, or None.

        :raises ToneCorrectionError: when the entry exists but is malformed or of
            another format or version.
        """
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
            lut = tuple(tuple(int(v) for v in row) for row in entry['lut'])
        except (KeyError, TypeError, ValueError) as exc:
            msg = f"metadata[{METADATA_KEY!r}]['lut'] must be three lists of ints"
            raise ToneCorrectionError(msg) from exc
        return cls(lut, dict(entry.get('fitted_on') or {}))  # type: ignore[arg-type]

    def describe(self) -> str:
        """Return a one-line summary (for logs)."""
        return (f'right-image tone correction (largest change {self.largest_change()} '
                'levels)')
