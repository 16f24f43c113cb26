"""Training-crop augmentation for dataset items (no flips: they break stereo geometry)."""

from __future__ import annotations

from typing import Dict, Optional, Tuple

import numpy as np
import torch
from torch.utils.data import Dataset


class RandomCrop(Dataset):
    """
    Random fixed-size crops of another dataset's items, deterministic per (seed, epoch, index).

    :param size: crop (height, width); smaller items are zero-padded, ``valid`` False.
    :param max_disparity: GT above it is made invalid.
    """

    def __init__(self, dataset: Dataset, size: Tuple[int, int], *, seed: int = 0,
                 max_disparity: Optional[float] = None) -> None:
        """Wrap ``dataset``."""
        if size[0] < 1 or size[1] < 1:
            msg = f'crop size must be positive, got {size}'
            raise ValueError(msg)
        self.dataset = dataset
        self.size = (int(size[0]), int(size[1]))
        self.seed = int(seed)
        self.epoch = 0
        self.max_disparity = max_disparity

    def set_epoch(self, epoch: int) -> None:
        """Select the crops of ``epoch`` (>= 0)."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        """Return the wrapped dataset's length."""
        return len(self.dataset)

    def __getitem__(self, index: int) -> Dict[str, torch.Tensor]:
        """Return a random crop of item ``index``."""
        item = self.dataset[index]
        rng = np.random.default_rng([self.seed, self.epoch, int(index)])
        ch, cw = self.size
        h, w = item['left'].shape[-2:]
        y0 = int(rng.integers(0, h - ch + 1)) if h > ch else 0
        x0 = int(rng.integers(0, w - cw + 1)) if w > cw else 0
        out = {}
        for key, value in item.items():
            if not (torch.is_tensor(value) and value.dim() == 3):
                out[key] = value
                continue
            patch = value[:, y0:y0 + ch, x0:x0 + cw]
            ph, pw = ch - patch.shape[1], cw - patch.shape[2]
            if ph or pw:
                padded = torch.zeros((value.shape[0], ch, cw), dtype=value.dtype)
                padded[:, :patch.shape[1], :patch.shape[2]] = patch
                patch = padded
            out[key] = patch.contiguous()
        if self.max_disparity is not None and 'valid' in out:
            out['valid'] = out['valid'] & (out['disparity'] <= self.max_disparity)
        return out
