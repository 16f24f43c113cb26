"""Settings of the procedural stereo generator."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SyntheticConfig:
    """
    Settings of the procedural stereo generator (sizes and disparities in px).

    :ivar typical_max_disparity: most samples draw their maximum from
        ``[0.15, 1] * typical_max_disparity``; ``large_disparity_prob`` of them from up to
        ``max_disparity``.
    :ivar min_objects: fewest foreground objects per scene; ``max_objects`` most.
    :ivar thin_object_prob: probability that an object is a pole/bar or a wire.
    :ivar hole_prob: probability that a solid object has a hole.
    :ivar max_slope: largest ``|b|`` (horizontal disparity gradient, px/px).
    :ivar max_vertical_slope: largest ``|c|`` (vertical disparity gradient, px/px).
    :ivar photo_texture_prob: probability of a photograph texture; ``textureless_prob`` of
        a flat or gradient layer, ``repetitive_prob`` of stripes or a checkerboard.
    :ivar augment: apply the photometric augmentation (off: augmented == clean).
    :ivar grayscale_prob: probability that both views are converted to gray.
    :ivar blur_prob: probability of a blur (per-view sigma up to ``max_blur_sigma``).
    :ivar max_noise_std: largest Gaussian noise standard deviation (gray levels).
    :ivar asymmetry: strength of the per-view photometric differences (0 = equal).
    """

    height: int = 256
    width: int = 320
    max_disparity: float = 160.0
    typical_max_disparity: float = 100.0
    large_disparity_prob: float = 0.25
    min_objects: int = 4
    max_objects: int = 14
    thin_object_prob: float = 0.25
    hole_prob: float = 0.25
    max_slope: float = 0.15
    max_vertical_slope: float = 0.3
    photo_texture_prob: float = 0.55
    textureless_prob: float = 0.12
    repetitive_prob: float = 0.1
    augment: bool = True
    grayscale_prob: float = 0.1
    blur_prob: float = 0.3
    max_blur_sigma: float = 1.2
    max_noise_std: float = 5.0
    asymmetry: float = 1.0

    def __post_init__(self) -> None:
        """Validate the settings so that a bad config fails at construction."""
        if self.height < 8 or self.width < 8:
            msg = f'image size must be at least 8x8, got {self.height}x{self.width}'
            raise ValueError(msg)
        if not 1.0 <= self.max_disparity <= 4 * self.width:
            msg = f'max_disparity must be in [1, 4*width], got {self.max_disparity}'
            raise ValueError(msg)
        if self.typical_max_disparity <= 0:
            msg = f'typical_max_disparity must be > 0, got {self.typical_max_disparity}'
            raise ValueError(msg)
        if not 0 <= self.min_objects <= self.max_objects:
            msg = (f'need 0 <= min_objects <= max_objects, got {self.min_objects} and '
                   f'{self.max_objects}')
            raise ValueError(msg)
        if not 0.0 <= self.max_slope < 0.5:
            msg = f'max_slope must be in [0, 0.5), got {self.max_slope}'
            raise ValueError(msg)
        if self.max_vertical_slope < 0:
            msg = f'max_vertical_slope must be >= 0, got {self.max_vertical_slope}'
            raise ValueError(msg)
        for name in ('large_disparity_prob', 'thin_object_prob', 'hole_prob',
                     'photo_texture_prob', 'textureless_prob', 'repetitive_prob',
                     'grayscale_prob', 'blur_prob'):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                msg = f'{name} must be a probability in [0, 1], got {value}'
                raise ValueError(msg)
        texture_total = self.photo_texture_prob + self.textureless_prob + self.repetitive_prob
        if texture_total > 1.0:
            msg = ('photo_texture_prob + textureless_prob + repetitive_prob must be <= 1, '
                   f'got {texture_total}')
            raise ValueError(msg)
        if self.max_blur_sigma < 0 or self.max_noise_std < 0 or self.asymmetry < 0:
            msg = 'max_blur_sigma, max_noise_std and asymmetry must be >= 0'
            raise ValueError(msg)
