"""Where evaluation pairs come from: Motorcycle, a synthetic validation set, datasets."""

from __future__ import annotations

from pathlib import Path
from typing import Iterator, Optional, Tuple, Union

import numpy as np

from .datasets import open_dataset
from .motorcycle import load_motorcycle
from .pair import StereoPair
from .synthetic import SyntheticConfig, SyntheticStereo

# Validation seed of the synthetic set; training uses other seeds (default 0).
SYNTHETIC_VALIDATION_SEED = 12345
SYNTHETIC_VALIDATION_SIZE = 20
DATASET_NAMES = ('sceneflow', 'kitti2015', 'kitti2012', 'middlebury', 'eth3d', 'synthetic')


def synthetic_pairs(count: int = SYNTHETIC_VALIDATION_SIZE, *,
                    config: SyntheticConfig = SyntheticConfig(),
                    seed: int = SYNTHETIC_VALIDATION_SEED) -> Iterator[StereoPair]:
    """Yield ``count`` generated pairs (augmented views) of data set ``seed`` for validation."""
    dataset = SyntheticStereo(config, length=max(1, count), seed=seed)
    for index in range(count):
        s = dataset.sample(index)
        yield StereoPair(f'synthetic_{index:04d}', s.left, s.right, s.disparity,
                         np.isfinite(s.disparity),
                         metadata={'dataset': 'synthetic', 'seed': seed, 'index': index,
                                   'occluded_fraction': float(s.occluded.mean())})


def dataset_pairs(name: str, root: Union[str, Path], limit: Optional[int] = None,
                  **kwargs) -> Tuple[Iterator[StereoPair], int]:
    """Return (iterator, count) of the first ``limit`` pairs of reader ``name`` at ``root``."""
    dataset = open_dataset(name, root, **kwargs)
    count = len(dataset) if limit is None else min(len(dataset), limit)
    return (dataset.read(i) for i in range(count)), count


def open_pairs(*, pair: Optional[str] = None, dataset: Optional[str] = None,
               root: Optional[Union[str, Path]] = None, limit: Optional[int] = None,
               synthetic_config: SyntheticConfig = SyntheticConfig(),
               **kwargs) -> Tuple[Iterator[StereoPair], int]:
    """
    Return the pairs named by the CLI options and their count.

    ``pair``: 'motorcycle' (default without ``dataset``); ``dataset``: one of
    :data:`DATASET_NAMES` (``root`` needed except for 'synthetic').

    :raises ValueError: for unknown names, both or a missing ``root``.
    """
    if pair is not None and dataset is not None:
        msg = 'choose either a pair or a dataset, not both'
        raise ValueError(msg)
    if dataset is None:
        if (pair or 'motorcycle') != 'motorcycle':
            msg = f"unknown pair {pair!r}; the built-in pair is 'motorcycle'"
            raise ValueError(msg)
        return iter([load_motorcycle()]), 1
    if dataset not in DATASET_NAMES:
        msg = f'unknown dataset {dataset!r}; choose one of {", ".join(DATASET_NAMES)}'
        raise ValueError(msg)
    if dataset == 'synthetic':
        count = SYNTHETIC_VALIDATION_SIZE if limit is None else limit
        return synthetic_pairs(count, config=synthetic_config), count
    if root is None:
        msg = f'dataset {dataset!r} needs --root DIR'
        raise ValueError(msg)
    return dataset_pairs(dataset, root, limit, **kwargs)
