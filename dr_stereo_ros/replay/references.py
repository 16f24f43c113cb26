"""Reference outputs (``.npz``, on a ``stride`` grid) of the sample bags: store, load, compare."""

from __future__ import annotations

from dataclasses import dataclass
import json
from pathlib import Path
from typing import Any, Dict, Mapping, Sequence, Union

import numpy as np

from .bag import bag_messages, jazzy_typestore, open_reader
from .errors import ReplayError
from .topics import output_topic
from ..processing.messages import decode_image
from ..processing.sync import header_stamp_ns
from ..processing.topics import Output

#: The outputs stored in references, by their names in a reference file.
REFERENCE_OUTPUTS: Dict[str, Output] = {'disparity': Output.DISPARITY,
                                        'uncertainty': Output.UNCERTAINTY,
                                        'depth': Output.DEPTH}


@dataclass(frozen=True)
class Tolerance:
    """Image agreement: ``min_fraction`` of pixels with ``|a - b| <= atol + rtol * |b|``."""

    atol: float
    rtol: float = 0.0
    min_fraction: float = 0.999

    def agreement(self, actual: np.ndarray, expected: np.ndarray) -> float:
        """Return the fraction of ``actual``'s pixels agreeing; ValueError on other shapes."""
        actual = np.asarray(actual, np.float64)
        expected = np.asarray(expected, np.float64)
        if actual.shape != expected.shape:
            msg = f'shape {actual.shape} differs from the reference {expected.shape}'
            raise ValueError(msg)
        with np.errstate(invalid='ignore'):
            close = np.abs(actual - expected) <= self.atol + self.rtol * np.abs(expected)
        same_special = (np.isnan(actual) & np.isnan(expected)) | (
            np.isinf(actual) & (actual == expected))
        return float(np.mean(close | same_special))


#: Tolerances of the reference tests: about 10x the largest difference measured
#: between CPU code paths (thread counts, AVX-512/AVX2/SSE kernels); up to 0.1 % of
#: the pixels may differ more (bags/README.md explains them).
TOLERANCES: Dict[str, Tolerance] = {
    'disparity': Tolerance(atol=1e-3, rtol=1e-5),
    'uncertainty': Tolerance(atol=1e-4),
    'depth': Tolerance(atol=1e-4, rtol=1e-4),
}


def read_output_images(bag: Union[str, Path], namespace: str) -> Dict[str, Dict[int, np.ndarray]]:
    """Return {output: {stamp ns: float32 image}} of ``bag``; ReplayError if unreadable."""
    typestore = jazzy_typestore()
    topics = {output_topic(namespace, out.value): name
              for name, out in REFERENCE_OUTPUTS.items()}
    frames: Dict[str, Dict[int, np.ndarray]] = {name: {} for name in REFERENCE_OUTPUTS}
    reader = open_reader(bag)
    try:
        for topic, _, msg in bag_messages(reader, topics, typestore):
            name = topics[topic]
            image = msg.image if REFERENCE_OUTPUTS[name] is Output.DISPARITY else msg
            stamp = header_stamp_ns(msg)
            frames[name][stamp] = np.array(decode_image(image).pixels, np.float32)
    finally:
        reader.close()
    return frames


@dataclass(frozen=True)
class Reference:
    """Stored reference outputs: ``stamps`` (N,) int64 ns, ``images`` {output: (N, h, w)}."""

    stamps: np.ndarray
    images: Dict[str, np.ndarray]
    stride: int
    metadata: Dict[str, Any]

    def grid(self, image: np.ndarray) -> np.ndarray:
        """Return ``image`` (full resolution) on this reference's grid."""
        return image[::self.stride, ::self.stride]


def save_reference(path: Union[str, Path], frames: Mapping[str, Mapping[int, np.ndarray]],
                   stamps: Sequence[int], *, stride: int = 1,
                   metadata: Mapping[str, Any] = ()) -> Path:
    """Write the reference of ``frames`` at ``stamps``; raise ReplayError for a missing stamp."""
    path = Path(path)
    arrays = {}
    for name in REFERENCE_OUTPUTS:
        missing = [s for s in stamps if s not in frames[name]]
        if missing:
            msg = f'no {name} output for stamps {missing}; cannot write {path}'
            raise ReplayError(msg)
        arrays[name] = np.stack([frames[name][s][::stride, ::stride] for s in stamps])
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, stamps=np.asarray(stamps, np.int64), stride=np.int64(stride),
                        metadata=np.array(json.dumps(dict(metadata), sort_keys=True)),
                        **arrays)
    return path


def load_reference(path: Union[str, Path]) -> Reference:
    """Read a reference of :func:`save_reference`; FileNotFoundError when missing."""
    path = Path(path)
    if not path.is_file():
        msg = (f'reference {path} does not exist; create it with '
               '`python scripts/make_sample_bags.py --references`')
        raise FileNotFoundError(msg)
    with np.load(path, allow_pickle=False) as data:
        return Reference(stamps=data['stamps'], stride=int(data['stride']),
                         images={name: data[name] for name in REFERENCE_OUTPUTS},
                         metadata=json.loads(str(data['metadata'])))


def compare_to_reference(frames: Mapping[str, Mapping[int, np.ndarray]],
                         reference: Reference,
                         tolerances: Mapping[str, Tolerance] = TOLERANCES
                         ) -> Dict[str, Dict[int, float]]:
    """Return {output: {stamp: agreeing fraction}}; a missing frame gets 0.0."""
    scores: Dict[str, Dict[int, float]] = {}
    for name in REFERENCE_OUTPUTS:
        scores[name] = {}
        for i, stamp in enumerate(int(s) for s in reference.stamps):
            image = frames[name].get(stamp)
            scores[name][stamp] = 0.0 if image is None else tolerances[name].agreement(
                reference.grid(image), reference.images[name][i])
    return scores
