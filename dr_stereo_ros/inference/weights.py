"""Registry of shipped weights (:class:`Weights`): file, preset, recipe and scores."""

from __future__ import annotations

from dataclasses import dataclass
import enum
from pathlib import Path
from typing import Optional, Tuple

#: The folder of the shipped weights files (inside the installed package).
WEIGHTS_DIR = Path(__file__).resolve().parent.parent / 'weights'


@dataclass(frozen=True)
class WeightsMetrics:
    """Scores of one weights file as fractions: synthetic validation and held-out Motorcycle."""

    synthetic_bad2: float
    synthetic_epe: float
    motorcycle_bad2: float
    motorcycle_epe: float
    motorcycle_density: float
    motorcycle_auc: float
    motorcycle_oracle_auc: float
    motorcycle_random_auc: float
    sgbm_bad2: float
    sgbm_epe: float
    sgbm_density: float


@dataclass(frozen=True)
class WeightsTiming:
    """One side-by-side ``dr-stereo-bench`` run at Motorcycle size (median ms)."""

    cpu: str
    precision: str
    milliseconds: float
    sgbm_milliseconds: float


@dataclass(frozen=True)
class WeightsInfo:
    """One shipped weights file and how it came to be."""

    file_name: str
    preset: str
    title: str
    training_data: str
    recipe: Tuple[str, ...]
    metrics: WeightsMetrics
    timing: Optional[WeightsTiming] = None

    @property
    def path(self) -> Path:
        """Return the file inside the installed package."""
        return WEIGHTS_DIR / self.file_name


class Weights(enum.Enum):
    """The shipped weights; ``DEFAULT`` is an alias of the one loaded by default."""

    LITE_IMAGENET = WeightsInfo(
        file_name='dr_stereo_lite.pt',
        preset='lite-imagenet',
        title='DR-Stereo `lite-imagenet`, bundled',
        training_data='procedural synthetic scenes only (no real images); '
                      'encoder initialised from ImageNet',
        recipe=(
            'dr-stereo-train --run-dir RUN5 --preset lite-imagenet --steps 1000 --lr 6e-5 '
            '--encoder-lr-scale 0.2 --train-iters 4 --udr-step 1.5 --seed 25 '
            '--validate-every 250 --val-samples 48 --threads 2 '
            '--init-weights LITE_RUN9.pt',
            'dr-stereo-train --run-dir RUN5 --export LITE_IMAGENET_RUN5.pt '
            '--valid-iters 1 --bn-batches 50 --udr-step 1.5',
            'dr-stereo-train --run-dir UEC1 --preset lite-imagenet --trained-part uncertainty '
            '--steps 600 --lr 1e-4 --train-iters 1 --valid-iters 1 --udr-step 1.5 --seed 28 '
            '--validate-every 150 --val-samples 48 --threads 2 '
            '--init-weights LITE_IMAGENET_RUN5.pt',
            'dr-stereo-train --run-dir UEC1 --export LITE_IMAGENET_UEC1.pt '
            '--valid-iters 1 --bn-batches 50 --udr-step 1.5',
            'dr-stereo-train --run-dir WHOLE1 --preset lite-imagenet --steps 150 --lr 3e-5 '
            '--encoder-lr-scale 0.2 --train-iters 1 --valid-iters 1 --udr-step 1.5 --seed 33 '
            '--validate-every 150 --val-samples 48 --threads 2 --workers 0 '
            '--init-weights LITE_IMAGENET_UEC1.pt',
            'dr-stereo-train --run-dir WHOLE1 --export dr_stereo_ros/weights/dr_stereo_lite.pt '
            '--valid-iters 1 --bn-batches 50 --udr-step 1.5',
            'dr-stereo-calibrate --checkpoint dr_stereo_ros/weights/dr_stereo_lite.pt '
            '--precision fp32',
        ),
        metrics=WeightsMetrics(
            synthetic_bad2=0.2088, synthetic_epe=3.04,
            motorcycle_bad2=0.1140, motorcycle_epe=1.59, motorcycle_density=1.0,
            motorcycle_auc=0.0385, motorcycle_oracle_auc=0.010, motorcycle_random_auc=0.114,
            sgbm_bad2=0.1867, sgbm_epe=4.15, sgbm_density=0.868),
        timing=WeightsTiming(cpu='2-core AMD EPYC (AVX2)', precision='fp32',
                             milliseconds=1250, sgbm_milliseconds=37),
    )
    FAST = WeightsInfo(
        file_name='dr_stereo_fast.pt',
        preset='fast',
        title='DR-Stereo `fast` (preview)',
        training_data='procedural synthetic scenes only (no real images), with the '
                      'bundled network as teacher; trained from scratch',
        recipe=(
            'dr-stereo-train --run-dir FAST1 --preset fast --steps 7000 --teacher default '
            '--distill-every 3 --validate-every 500 --val-samples 48 --val-small-samples 16 '
            '--threads 2 --workers 1 --lr 8e-4 --seed 41 '
            '--train-domains standard,photometric,small   # stopped after step 2,000',
            'dr-stereo-train --run-dir FAST2 --preset fast --steps 3000 --teacher default '
            '--distill-every 3 --validate-every 500 --val-samples 48 --val-small-samples 16 '
            '--threads 2 --workers 1 --lr 5e-4 --seed 42 '
            '--train-domains standard,photometric,small --init-weights FAST1/best.pt',
            'dr-stereo-train --run-dir FAST3 --preset fast --steps 6500 --teacher default '
            '--distill-every 3 --validate-every 500 --val-samples 48 --val-small-samples 16 '
            '--threads 2 --workers 1 --lr 4e-4 --seed 43 '
            '--train-domains standard,photometric,camera,small --init-weights FAST2/best.pt',
            'dr-stereo-train --run-dir FAST5 --preset fast --steps 5000 --teacher default '
            '--distill-every 3 --validate-every 500 --val-samples 48 --val-small-samples 16 '
            '--threads 2 --workers 1 --lr 3e-4 --seed 45 '
            '--train-domains standard,photometric,camera,small --train-iters 2 '
            '--valid-iters 2 --init-weights FAST3/best.pt',
            'dr-stereo-train --run-dir FAST7 --preset fast --steps 5000 --teacher default '
            '--distill-every 3 --validate-every 500 --val-samples 48 --val-small-samples 16 '
            '--threads 2 --workers 1 --lr 1.5e-4 --seed 47 '
            '--train-domains standard,photometric,camera,small --train-iters 2 '
            '--valid-iters 2 --init-weights FAST5/best.pt',
            'dr-stereo-train --run-dir FAST7 --export dr_stereo_ros/weights/dr_stereo_fast.pt '
            '--bn-batches 50 --valid-iters 2',
            'dr-stereo-calibrate --checkpoint dr_stereo_ros/weights/dr_stereo_fast.pt '
            '--precision fp32',
        ),
        metrics=WeightsMetrics(
            synthetic_bad2=0.2751, synthetic_epe=4.26,
            motorcycle_bad2=0.1383, motorcycle_epe=1.92, motorcycle_density=1.0,
            motorcycle_auc=0.0627, motorcycle_oracle_auc=0.0137, motorcycle_random_auc=0.1383,
            sgbm_bad2=0.1867, sgbm_epe=4.15, sgbm_density=0.868),
        timing=WeightsTiming(cpu='2-core AMD EPYC (AVX2)', precision='fp32',
                             milliseconds=137, sgbm_milliseconds=37),
    )
    DEFAULT = LITE_IMAGENET

    def __repr__(self) -> str:
        """Return ``Weights.NAME`` (not the whole record)."""
        return f'Weights.{self.name}'

    @property
    def info(self) -> WeightsInfo:
        """Return the member's :class:`WeightsInfo`."""
        return self.value

    @classmethod
    def parse(cls, name: str) -> 'Weights':
        """Return the member called ``name`` (case-insensitive), with the choices on error."""
        try:
            return cls[name.upper().replace('-', '_')]
        except KeyError:
            choices = ', '.join(member.lower() for member in cls.__members__)
            raise ValueError(f'unknown weights {name!r}; choose one of: {choices}') from None


#: The default weights file (kept as a name for existing callers).
BUNDLED_WEIGHTS = Weights.DEFAULT.info.path


def _percent(fraction: float) -> str:
    return f'{100 * fraction:.1f} %'


def results_table(members: Optional[Tuple[Weights, ...]] = None) -> str:
    """Render the README's results table: ``members`` (default: all), SGBM from the first's run."""
    members = tuple(Weights) if members is None else members
    rows = ['| method | bad-2 | EPE (px) | density | uncertainty AUC, lower is better '
            '(oracle / random) | time (ms) |',
            '| --- | ---: | ---: | ---: | --- | ---: |']
    for member in members:
        metrics, timing = member.info.metrics, member.info.timing
        time = '–' if timing is None else f'{timing.milliseconds:.0f}'
        rows.append(f'| {member.info.title} | **{_percent(metrics.motorcycle_bad2)}** | '
                    f'**{metrics.motorcycle_epe:.2f}** | '
                    f'{100 * metrics.motorcycle_density:.0f} % | '
                    f'{metrics.motorcycle_auc:.3f} ({metrics.motorcycle_oracle_auc:.3f} / '
                    f'{metrics.motorcycle_random_auc:.3f}) | {time} |')
    first = members[0].info
    sgbm_time = '–' if first.timing is None else f'{first.timing.sgbm_milliseconds:.0f}'
    rows.append(f'| OpenCV SGBM (3-way, 64 disparities) | {_percent(first.metrics.sgbm_bad2)} | '
                f'{first.metrics.sgbm_epe:.2f} | {100 * first.metrics.sgbm_density:.1f} % | – | '
                f'{sgbm_time} |')
    return '\n'.join(rows)
