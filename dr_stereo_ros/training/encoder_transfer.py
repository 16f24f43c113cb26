"""Warm start after an encoder swap: 1x1 adapters fitted by ridge regression (docs/network.md)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Tuple

import torch

from ..model.backbone import FeatureNetwork
from ..model.config import FeatureEncoder


@dataclass(frozen=True)
class AdapterFit:
    """
    Result of :func:`fit_encoder_adapters`.

    :ivar r_squared: per level (1/4 .. 1/32), the share of the old features' variance
        reproduced on the fitting images; ``images``: how many were used.
    """

    r_squared: Tuple[float, ...]
    images: int


@torch.no_grad()
def fit_encoder_adapters(target: FeatureNetwork, source: FeatureNetwork,
                         images: Iterable[torch.Tensor], ridge: float = 1e-3) -> AdapterFit:
    """
    Set ``target``'s adapters (in place) to the ridge-regression map onto ``source``'s features.

    :param target: a feature network with the EfficientNet-Lite0 encoder.
    :param images: batches (B, 3, H, W) in [-1, 1], H and W multiples of 32.
    :param ridge: Tikhonov regularisation, relative to the mean feature energy.
    :raises ValueError: when ``target`` has no adapters or ``images`` is empty.
    """
    if target.encoder_kind is not FeatureEncoder.EFFICIENTNET_LITE0:
        msg = 'fit_encoder_adapters needs a target with the EfficientNet-Lite0 encoder'
        raise ValueError(msg)
    was_training = (target.training, source.training)
    target.eval()
    source.eval()
    gram = cross = energy = means = None
    used = 0
    try:
        for batch in images:
            batch = batch.float()
            new = target.encoder(batch * target.input_scale + target.input_shift)[1:]
            old = source._encode(batch)
            rows = [_as_rows(f, bias=True) for f in new]
            wanted = [_as_rows(f, bias=False) for f in old]
            if gram is None:
                gram = [x.T @ x for x in rows]
                cross = [x.T @ y for x, y in zip(rows, wanted)]
                energy = [(y * y).sum(0) for y in wanted]
                means = [y.sum(0) for y in wanted]
            else:
                for i, (x, y) in enumerate(zip(rows, wanted)):
                    gram[i] += x.T @ x
                    cross[i] += x.T @ y
                    energy[i] += (y * y).sum(0)
                    means[i] += y.sum(0)
            used += batch.shape[0]
    finally:
        target.train(was_training[0])
        source.train(was_training[1])
    if gram is None:
        msg = 'no images to fit the encoder adapters on'
        raise ValueError(msg)
    r_squared = []
    for i, adapter in enumerate(target.adapters):
        g = gram[i]
        n = g[-1, -1]  # the bias column's count of rows
        reg = ridge * torch.diagonal(g)[:-1].mean()
        eye = torch.eye(g.shape[0], dtype=g.dtype)
        eye[-1, -1] = 0.0  # the bias is not regularised
        solution = torch.linalg.solve(g + reg * eye, cross[i])  # (C_in + 1, C_out)
        weight, bias = solution[:-1].T, solution[-1]
        adapter.weight.copy_(weight.reshape(adapter.weight.shape).to(adapter.weight.dtype))
        adapter.bias.copy_(bias.to(adapter.bias.dtype))
        # Residual energy of the fit: y'y - 2 w'X'y + w'X'Xw, summed over channels.
        residual = (energy[i].sum() - 2 * (solution * cross[i]).sum()
                    + (solution * (g @ solution)).sum())
        total = energy[i].sum() - (means[i] ** 2).sum() / n
        r_squared.append(float(1.0 - residual / total))
    return AdapterFit(r_squared=tuple(r_squared), images=used)


def _as_rows(features: torch.Tensor, *, bias: bool) -> torch.Tensor:
    """(B, C, H, W) -> (B*H*W, C) float64, with a column of ones when ``bias``."""
    rows = features.permute(0, 2, 3, 1).reshape(-1, features.shape[1]).double()
    if bias:
        rows = torch.cat((rows, torch.ones_like(rows[:, :1])), dim=1)
    return rows
