"""The generator as a map-style torch dataset, deterministic per (seed, index)."""

from __future__ import annotations

from typing import Dict, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from .config import SyntheticConfig
from .domains import domain_config, SyntheticDomain, trainable_domains
from .render import render_pair, SyntheticSample


class SyntheticStereo(Dataset):
    """
    Map-style dataset of procedural stereo pairs, deterministic per (seed, index).

    Items: ``left``/``right`` float32 (3, H, W) in [0, 255], ``disparity`` float32 (1, H, W)
    left-view px, ``valid`` and ``occluded`` bool (1, H, W). ValueError for ``length`` < 1 or
    ``seed`` < 0.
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
        """Render item ``index`` as a :class:`SyntheticSample`; IndexError out of range."""
        index = int(index)
        if not 0 <= index < self.length:
            msg = f'index {index} out of range for a dataset of length {self.length}'
            raise IndexError(msg)
        rng = np.random.default_rng([self.seed, index])
        return render_pair(rng, self._config_of(index))

    def _config_of(self, index: int) -> SyntheticConfig:
        """Return the generator settings item ``index`` is rendered with."""
        return self.config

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


class DomainMixture(SyntheticStereo):
    """
    Procedural pairs whose item ``i`` comes from domain ``i % len(domains)``, seed ``[seed, i]``.

    :raises ValueError: as :func:`~.domains.trainable_domains` (e.g. for ``shifted``).
    """

    def __init__(self, domains: Sequence[SyntheticDomain],
                 config: SyntheticConfig = SyntheticConfig(), *,
                 length: int = 100_000, seed: int = 0) -> None:
        """Resolve each domain's settings at ``config``'s image size."""
        super().__init__(config, length=length, seed=seed)
        self.domains = trainable_domains(domains)
        self.configs = tuple(domain_config(d, config, keep_size=True) for d in self.domains)

    def _config_of(self, index: int) -> SyntheticConfig:
        """Return the settings of item ``index``'s domain."""
        return self.configs[index % len(self.configs)]
