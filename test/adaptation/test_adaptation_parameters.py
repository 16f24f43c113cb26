"""Which parameters an adaptation updates: each group, and every other one frozen."""

from dr_stereo_ros.adaptation.parameters import (AdaptedParameters, batch_norm_parameters,
                                                 select_parameters)
from dr_stereo_ros.model import DRStereo, DRStereoConfig
import pytest
from torch import nn


def _ids(params):
    return {id(p) for p in params}


def _model(**overrides):
    return DRStereo(DRStereoConfig.lite().with_overrides(**overrides))


def test_each_group_is_what_it_names_and_the_rest_is_frozen():
    model = _model()
    norms = _ids(batch_norm_parameters(model))
    assert norms and all(isinstance(m, nn.modules.batchnorm._BatchNorm)
                         for m in model.modules()
                         if any(id(p) in norms for p in m.parameters(recurse=False)))
    refinement = _ids(p for name in ('update_block', 'context_zqr_convs', 'uec', 'spx_2_gru',
                                     'spx_gru')
                      for p in getattr(model, name).parameters())
    expected = {AdaptedParameters.NORM: norms,
                AdaptedParameters.REFINEMENT: refinement,
                AdaptedParameters.NORM_REFINEMENT: norms | refinement,
                AdaptedParameters.ALL: _ids(model.parameters())}
    for which, want in expected.items():
        chosen = select_parameters(model, which)
        assert _ids(chosen) == want, which
        assert len(chosen) == len(want)  # each parameter once
        assert all(p.requires_grad == (id(p) in want) for p in model.parameters()), which
    assert not any(id(p) in refinement for p in model.feature.parameters())


def test_the_refinement_includes_the_uncertainty_heads_image_cue():
    model = _model(uec_image_channels=8)
    chosen = _ids(select_parameters(model, AdaptedParameters.REFINEMENT))
    assert _ids(model.uec_image.parameters()) <= chosen
    assert _ids(model.uec.parameters()) <= chosen


def test_an_empty_group_is_an_error():
    model = _model()
    for module in model.modules():
        if isinstance(module, nn.modules.batchnorm._BatchNorm):
            module.weight, module.bias = None, None
            module.affine = False
    with pytest.raises(ValueError, match="no parameters in the group 'norm'"):
        select_parameters(model, AdaptedParameters.NORM)


def test_the_fast_networks_refinement_is_its_own_update_upsampling_and_head():
    from dr_stereo_ros.model import build_network
    model = build_network(DRStereoConfig.fast())
    chosen = _ids(select_parameters(model, AdaptedParameters.REFINEMENT))
    want = _ids(p for name in ('uec', 'refine_in', 'refine', 'delta', 'mask')
                for p in getattr(model, name).parameters())
    assert chosen == want
    assert not chosen & _ids(model.feature.parameters())
    assert not chosen & _ids(model.aggregate.parameters())
