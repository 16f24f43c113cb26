"""Typed configuration of the DR-Stereo network."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from enum import Enum
from typing import Any, Dict, Tuple


class FeatureEncoder(str, Enum):
    """Encoder of :class:`FeatureNetwork`: timm's MobileNetV2 or ImageNet EfficientNet-Lite0."""

    MOBILENETV2 = 'mobilenetv2_100'
    EFFICIENTNET_LITE0 = 'efficientnet_lite0'


class Architecture(str, Enum):
    """The network a config builds: IGEV-Stereo's, or the CPU-budget ``fast`` one."""

    IGEV = 'igev'
    FAST = 'fast'


@dataclass(frozen=True)
class DRStereoConfig:
    """
    Architecture and inference settings of a DR-Stereo network (defaults: :meth:`paper`).

    :ivar max_disp: largest disparity in full-resolution px, a multiple of 32.
    :ivar hidden_dims: ConvGRU hidden channels at 1/4, 1/8, 1/16 (first ``n_gru_layers``).
    :ivar n_gru_layers: ConvGRU levels (1..3).
    :ivar corr_levels: levels of the G_f pyramid.
    :ivar corr_radius: lookup radius r of G_f(d) (2r+1 taps per level).
    :ivar gwc_groups: groups of the group-wise correlation (divides 96).
    :ivar context_widths: context encoder channels: first, second and later stages.
    :ivar context_stem_stride: stride (1 or 2) of the context encoder's 7x7 stem.
    :ivar motion_dims: motion encoder channels: cost branch, disparity branch, output.
    :ivar disp_head_dim: hidden channels of the disparity head.
    :ivar disp_head_leak: negative slope of the disparity head's activation, in [0, 1)
        (0: ReLU; > 0: a leaky ReLU, whose units cannot die in training).
    :ivar uec_dims: channels of UEC's two residual blocks.
    :ivar uec_image_channels: hidden channels of UEC's :class:`~.uncertainty.ImageCue`; 0: none.
    :ivar udr_step: UDR step s, in 1/4-resolution px.
    :ivar udc_modulation: UDC modulation m, in 1/4-resolution px.
    :ivar train_iters: GRU updates in training.
    :ivar valid_iters: GRU updates at inference.
    :ivar feature_encoder: :class:`FeatureEncoder` (stored by its value).
    :ivar architecture: :class:`Architecture`; ``FAST`` (:mod:`.fast_stereo`) reads only
        ``max_disp``, ``hidden_dims[0]``, ``corr_radius``, ``uec_dims``, ``udr_step``,
        ``udc_modulation`` and the update counts.
    :raises ValueError: for invalid settings.
    """

    max_disp: int = 192
    hidden_dims: Tuple[int, int, int] = (128, 128, 128)
    n_gru_layers: int = 3
    corr_levels: int = 2
    corr_radius: int = 4
    gwc_groups: int = 8
    context_widths: Tuple[int, int, int] = (64, 96, 128)
    context_stem_stride: int = 1
    motion_dims: Tuple[int, int, int] = (64, 64, 128)
    disp_head_dim: int = 256
    disp_head_leak: float = 0.0
    uec_dims: Tuple[int, int] = (64, 32)
    uec_image_channels: int = 0
    udr_step: float = 2.0
    udc_modulation: float = 2.0
    train_iters: int = 22
    valid_iters: int = 32
    feature_encoder: FeatureEncoder = FeatureEncoder.MOBILENETV2
    architecture: Architecture = Architecture.IGEV

    def __post_init__(self) -> None:
        """Validate the settings so that a bad config fails at construction."""
        for name, kind in (('feature_encoder', FeatureEncoder), ('architecture', Architecture)):
            try:
                object.__setattr__(self, name, kind(getattr(self, name)))
            except ValueError:
                choices = [e.value for e in kind]
                msg = f'{name} must be one of {choices}, got {getattr(self, name)!r}'
                raise ValueError(msg) from None
        if self.max_disp < 32 or self.max_disp % 32 != 0:
            # max_disp / 4 bins are halved three times by the 3-D hourglass.
            msg = f'max_disp must be a positive multiple of 32, got {self.max_disp}'
            raise ValueError(msg)
        if not 1 <= self.n_gru_layers <= 3:
            msg = f'n_gru_layers must be 1, 2 or 3, got {self.n_gru_layers}'
            raise ValueError(msg)
        if len(self.hidden_dims) != 3 or min(self.hidden_dims) <= 0:
            msg = f'hidden_dims must be three positive ints, got {self.hidden_dims}'
            raise ValueError(msg)
        if self.context_stem_stride not in (1, 2):
            msg = f'context_stem_stride must be 1 or 2, got {self.context_stem_stride}'
            raise ValueError(msg)
        if self.corr_levels < 1 or self.corr_radius < 1:
            msg = 'corr_levels and corr_radius must be >= 1'
            raise ValueError(msg)
        if self.gwc_groups < 1 or 96 % self.gwc_groups != 0:
            msg = f'gwc_groups must divide the 96 matching channels, got {self.gwc_groups}'
            raise ValueError(msg)
        if self.uec_image_channels < 0:
            msg = ('uec_image_channels must be >= 0 (0: no image cue), got '
                   f'{self.uec_image_channels}')
            raise ValueError(msg)
        if not 0.0 <= self.disp_head_leak < 1.0:
            msg = f'disp_head_leak must be in [0, 1) (0: ReLU), got {self.disp_head_leak}'
            raise ValueError(msg)
        if self.udr_step < 0 or self.udc_modulation <= 0:
            msg = 'udr_step must be >= 0 and udc_modulation > 0'
            raise ValueError(msg)
        if self.train_iters < 1 or self.valid_iters < 1:
            msg = 'train_iters and valid_iters must be >= 1'
            raise ValueError(msg)

    @property
    def disparity_bins(self) -> int:
        """Return the number of disparity bins of the 1/4-resolution cost volume."""
        return self.max_disp // 4

    @property
    def geo_channels(self) -> int:
        """Return the channels of G_f(d): levels x taps x (8 geometry + 1 correlation)."""
        return self.corr_levels * (2 * self.corr_radius + 1) * (8 + 1)

    @classmethod
    def paper(cls) -> 'DRStereoConfig':
        """IGEV-Stereo's dimensions plus UEC: the accuracy/GPU preset (12.77 M)."""
        return cls()

    @classmethod
    def lite(cls) -> 'DRStereoConfig':
        """Return the CPU default: the same architecture, narrower and shallower, 4 GRU updates."""
        return cls(
            hidden_dims=(64, 64, 64),
            n_gru_layers=2,
            context_widths=(32, 48, 64),
            context_stem_stride=2,
            motion_dims=(48, 32, 64),
            disp_head_dim=96,
            uec_dims=(64, 32),
            train_iters=4,
            valid_iters=4,
        )

    @classmethod
    def lite_imagenet(cls) -> 'DRStereoConfig':
        """Return :meth:`lite` with EfficientNet-Lite0 features; ``lite`` weights warm-start it."""
        return cls.lite().with_overrides(feature_encoder=FeatureEncoder.EFFICIENTNET_LITE0)

    @classmethod
    def fast(cls) -> 'DRStereoConfig':
        """Return the CPU-budget network: 1/8 cost volume, 2-D aggregation, one refinement."""
        return cls(architecture=Architecture.FAST, hidden_dims=(48, 48, 48), corr_radius=3,
                   uec_dims=(24, 16), udr_step=0.0, train_iters=1, valid_iters=1)

    @classmethod
    def preset(cls, name: str) -> 'DRStereoConfig':
        """Return the preset called ``name`` (one of :data:`PRESETS`)."""
        presets = {'paper': cls.paper, 'lite': cls.lite, 'lite-imagenet': cls.lite_imagenet,
                   'fast': cls.fast}
        if name not in presets:
            msg = f'unknown preset {name!r}; choose one of {sorted(presets)}'
            raise ValueError(msg)
        return presets[name]()

    def to_dict(self) -> Dict[str, Any]:
        """Return the plain dict for checkpoints and JSON (defaults of newer keys left out)."""
        data = asdict(self)
        data['feature_encoder'] = self.feature_encoder.value
        data['architecture'] = self.architecture.value
        if not self.uec_image_channels:
            del data['uec_image_channels']
        if not self.disp_head_leak:
            del data['disp_head_leak']
        if self.architecture is Architecture.IGEV:
            del data['architecture']
        return data

    @classmethod
    def from_dict(cls, data: Dict[str, Any]) -> 'DRStereoConfig':
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            msg = f'unknown DRStereoConfig keys: {sorted(unknown)}'
            raise ValueError(msg)
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
        return cls(**values)

    def with_overrides(self, **changes: Any) -> 'DRStereoConfig':
        """Return a copy with some fields changed (validated again)."""
        return replace(self, **changes)


#: Names accepted by :meth:`DRStereoConfig.preset`.
PRESETS: Tuple[str, ...] = ('lite', 'lite-imagenet', 'paper', 'fast')
