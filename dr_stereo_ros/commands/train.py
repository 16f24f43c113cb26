"""``dr-stereo-train``: train DR-Stereo, resume runs and export the shipped weights."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
import sys
from typing import List, Optional

import torch

from ..data.synthetic.domains import SyntheticDomain, TRAINABLE_DOMAINS
from ..evaluation.record import motorcycle_record
from ..help_text import doc_description
from ..model.checkpoint import load_checkpoint, save_checkpoint
from ..model.config import PRESETS
from ..training.parameter_groups import TrainedPart
from ..training.trainer import TRAIN_PRECISIONS, TrainConfig, Trainer


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``dr-stereo-train``."""
    p = argparse.ArgumentParser(prog='dr-stereo-train', description=doc_description(__doc__))
    p.add_argument('--run-dir', type=Path, required=True,
                   help='run directory (checkpoints, logs); an existing run resumes')
    p.add_argument('--preset', choices=PRESETS, default='lite')
    p.add_argument('--steps', type=int, default=TrainConfig.steps)
    p.add_argument('--batch-size', type=int, default=TrainConfig.batch_size)
    p.add_argument('--crop', type=int, nargs=2, default=TrainConfig.crop,
                   metavar=('H', 'W'))
    p.add_argument('--lr', type=float, default=TrainConfig.lr)
    p.add_argument('--train-iters', type=int, default=None)
    p.add_argument('--precision', choices=TRAIN_PRECISIONS, default=TrainConfig.precision,
                   help="'auto' (default): bf16 autocast where it is fast (CUDA with bf16, "
                        'CPUs with AMX or AVX512-BF16), else fp32')
    p.add_argument('--channels-last', action=argparse.BooleanOptionalAction, default=None,
                   help='channels-last convolution weights (default: on on the CPU)')
    p.add_argument('--max-disparity', type=int, default=TrainConfig.max_disparity)
    p.add_argument('--checkpoint-minutes', type=float, default=TrainConfig.checkpoint_minutes)
    p.add_argument('--validate-every', type=int, default=TrainConfig.validate_every)
    p.add_argument('--val-samples', type=int, default=TrainConfig.val_samples,
                   help='synthetic validation pairs that choose best.pt')
    p.add_argument('--bn-batches', type=int, default=None,
                   help='recompute BatchNorm statistics over this many training batches '
                   f'before every validation (default {TrainConfig.bn_batches}; 0: keep '
                   "the moving averages); with --export: recompute them on the run's "
                   'training data before exporting (default there: keep them)')
    p.add_argument('--workers', type=int, default=TrainConfig.num_workers)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--threads', type=int, default=None, help='torch CPU threads')
    p.add_argument('--device', default='auto',
                   help="'auto' (CUDA when available), 'cpu', 'cuda' or 'cuda:N'; a run "
                   'may resume on another device')
    p.add_argument('--minutes', type=float, default=None,
                   help='stop (with a checkpoint) after this many minutes')
    p.add_argument('--init-from', type=Path, default=None,
                   help='official IGEV-Stereo checkpoint to start from (paper preset)')
    p.add_argument('--init-weights', type=Path, default=None,
                   help='dr_stereo_ros checkpoint to warm-start a new run from')
    p.add_argument('--export', type=Path, default=None,
                   help="write the run's best (else last) weights to this file and exit")
    p.add_argument('--export-last', action='store_true',
                   help='with --export: take last.pt (the end of the schedule) instead of '
                   'best.pt')
    p.add_argument('--valid-iters', type=int, default=None,
                   help="GRU updates at validation (default: the preset's); with --export: "
                   'the updates the exported weights run by default at inference (default: '
                   "the run's)")
    p.add_argument('--udr-step', type=float, default=None,
                   help='UDR fine-tuning magnitude s (1/4-resolution px; default: the '
                   "preset's); with --export: the s the exported weights use at "
                   "inference (default: the run's)")
    p.add_argument('--encoder-lr-scale', type=float, default=TrainConfig.encoder_lr_scale,
                   help="lite-imagenet: the ImageNet encoder's learning rate as a fraction "
                   'of --lr (its BatchNorms stay frozen); 0 (default) keeps it frozen')
    p.add_argument('--trained-part', choices=[part.value for part in TrainedPart],
                   default=TrainConfig.trained_part.value,
                   help="'uncertainty' trains only the UEC head, the rest frozen and run as "
                   "at inference, and keeps best.pt by the validation's uncertainty AUC; "
                   "'refinement' trains UEC, the context encoder and the GRU updates, "
                   'the encoder and cost volume frozen, and keeps best.pt by bad-1 '
                   "(default: 'whole')")
    p.add_argument('--val-small-samples', type=int, default=TrainConfig.val_small_samples,
                   help='small-disparity validation pairs (domain small, held-out seed) '
                        'scored with the standard ones (default: 0)')
    p.add_argument('--train-domains', default=SyntheticDomain.STANDARD.value,
                   help='synthetic domains the training pairs come from, in turn, as a '
                        'comma list of ' + ', '.join(d.value for d in TRAINABLE_DOMAINS)
                        + " (default: 'standard'). Validation always uses the standard pairs")
    p.add_argument('--uncertainty-loss-weight', type=float,
                   default=TrainConfig.uncertainty_loss_weight,
                   help="weight of the DR loss's uncertainty (UEC) term (default: 1, the "
                        "paper's sum)")
    p.add_argument('--uec-image-channels', type=int, default=None,
                   help="hidden channels of UEC's image cue, which lets the uncertainty "
                        "head see the left view (default: the preset's; 0: none). A "
                        'warm start from weights without it starts the cue at zero')
    _add_refinement_options(p)
    _add_distillation_options(p)
    p.add_argument('--no-progress', action='store_true')
    return p


def _add_refinement_options(p: argparse.ArgumentParser) -> None:
    """Add the options of refinement work: UDR's probe loss and the update block's surgery."""
    p.add_argument('--probe-loss-weight', type=float, default=TrainConfig.probe_loss_weight,
                   help='weight of the UEC loss at the two UDR probes d0 -/+ s '
                        "(default: 0, the paper's loss)")
    p.add_argument('--update-lr-scale', type=float, default=TrainConfig.update_lr_scale,
                   help='refinement runs: the disparity head and motion encoder train at '
                        'this multiple of --lr (default: 1)')
    p.add_argument('--restart-disparity-head', action='store_true',
                   help='runs warm-started with --init-weights that train the update '
                        'block: re-initialise the disparity head (seeded by --seed) with '
                        'a zero output, so updates start as no-ops and its units are alive')
    p.add_argument('--motion-feature-scale', type=float,
                   default=TrainConfig.motion_feature_scale,
                   help='runs warm-started with --init-weights that train the update '
                        "block: multiply the motion encoder's features by this, to bring "
                        "the GRU's inputs out of saturation (default: 1)")
    p.add_argument('--detach-upsampling-mask', action='store_true',
                   help="runs that train the update block: the GRU's upsampling mask reads "
                        'its state through detach(), so the full-resolution loss on the '
                        'mask does not saturate the GRU')
    p.add_argument('--state-noise', type=float, default=TrainConfig.state_noise,
                   help='runs that train the update block: add a smooth random offset of '
                        'up to this many 1/4-resolution px to the disparity the updates '
                        'start from, in training only (default: 0, none)')
    p.add_argument('--disp-head-leak', type=float, default=None,
                   help="negative slope of the disparity head's activation (default: the "
                        "preset's, 0: ReLU); > 0 keeps a restarted head's units from dying")


def _add_distillation_options(p: argparse.ArgumentParser) -> None:
    """Add the options of distilling from a teacher network."""
    p.add_argument('--teacher', default=None,
                   help="distil from this checkpoint's inference output as well as the "
                        "ground truth ('default': the bundled weights)")
    p.add_argument('--distill-weight', type=float, default=TrainConfig.distill_weight,
                   help='weight of the distillation loss (with --teacher; default: '
                        f'{TrainConfig.distill_weight:g})')
    p.add_argument('--distill-uncertainty-weight', type=float,
                   default=TrainConfig.distill_uncertainty_weight,
                   help="share of the teacher's uncertainty in the distillation loss "
                        f'(default: {TrainConfig.distill_uncertainty_weight:g})')
    p.add_argument('--distill-every', type=int, default=TrainConfig.distill_every,
                   help='distil on every n-th step only (the teacher runs on those; '
                        'default: 1)')


def main(argv: Optional[List[str]] = None) -> int:
    """Run the command line; return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.export is not None:
        return _export(args.run_dir, args.export, last=args.export_last,
                       valid_iters=args.valid_iters, bn_batches=args.bn_batches,
                       udr_step=args.udr_step)
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        config = _train_config(args)
    except ValueError as exc:
        parser.error(str(exc))
    train_set, val_set, data_meta = _synthetic_data(config)
    trainer = Trainer(config, args.run_dir, train_set, val_set, metadata=data_meta,
                      device=args.device, small_val_set=_small_validation(config))
    if not trainer.resume():
        if args.init_from is not None:
            trainer.init_from_igev(args.init_from)
        elif args.init_weights is not None:
            trainer.init_from_checkpoint(args.init_weights)
        else:
            trainer.init_pretrained_encoder()
    state = trainer.train(max_minutes=args.minutes, progress=not args.no_progress)
    print(f'stopped at step {state.step}/{config.steps}; checkpoint {trainer.last_path}')
    return 0


def _train_config(args: argparse.Namespace) -> TrainConfig:
    return TrainConfig(
        preset=args.preset, steps=args.steps, batch_size=args.batch_size,
        crop=tuple(args.crop), lr=args.lr, train_iters=args.train_iters,
        valid_iters=args.valid_iters,
        udr_step=args.udr_step,
        precision=args.precision, channels_last=args.channels_last,
        checkpoint_minutes=args.checkpoint_minutes,
        validate_every=args.validate_every, val_samples=args.val_samples, seed=args.seed,
        num_workers=args.workers, max_disparity=args.max_disparity,
        encoder_lr_scale=args.encoder_lr_scale, trained_part=TrainedPart(args.trained_part),
        update_lr_scale=args.update_lr_scale,
        restart_disparity_head=args.restart_disparity_head,
        motion_feature_scale=args.motion_feature_scale,
        detach_upsampling_mask=args.detach_upsampling_mask, state_noise=args.state_noise,
        train_domains=args.train_domains,
        uncertainty_loss_weight=args.uncertainty_loss_weight,
        uec_image_channels=args.uec_image_channels, disp_head_leak=args.disp_head_leak,
        val_small_samples=args.val_small_samples, probe_loss_weight=args.probe_loss_weight,
        teacher=_teacher_path(args.teacher), distill_weight=args.distill_weight,
        distill_uncertainty_weight=args.distill_uncertainty_weight,
        distill_every=args.distill_every,
        bn_batches=TrainConfig.bn_batches if args.bn_batches is None else args.bn_batches)


def _teacher_path(name: Optional[str]) -> Optional[str]:
    """Return the teacher's checkpoint path: a file, or a shipped weights name."""
    if name is None or Path(name).is_file():
        return name
    from ..inference.weights import Weights
    return str(Weights.parse(name).info.path)


def _synthetic_data(config: TrainConfig):
    from ..data.synthetic import DomainMixture, SyntheticConfig, SyntheticStereo
    height, width = config.crop
    synth = SyntheticConfig(height=height, width=width)
    train = DomainMixture(config.train_domains, synth,
                          length=config.steps * config.batch_size + 1000, seed=config.seed)
    val = SyntheticStereo(synth, length=1000, seed=12345)
    domains = ', '.join(d.value for d in config.train_domains)
    meta = {'training_data': 'dr_stereo_ros.data.synthetic procedural scenes '
                             f'({height}x{width}, seed {config.seed}, domains {domains}); '
                             'no real data',
            'synthetic_config': repr(synth)}
    return train, val, meta


def _small_validation(config: TrainConfig):
    from ..data.synthetic import SyntheticConfig, SyntheticStereo
    from ..data.synthetic.domains import domain_config
    from ..evaluation.calibration_data import HELD_OUT_SEEDS
    if not config.val_small_samples:
        return None
    height, width = config.crop
    synth = domain_config(SyntheticDomain.SMALL, SyntheticConfig(height=height, width=width))
    return SyntheticStereo(synth, length=config.val_small_samples,
                           seed=HELD_OUT_SEEDS[SyntheticDomain.SMALL])


def _export(run_dir: Path, target: Path, last: bool = False,
            valid_iters: Optional[int] = None, bn_batches: Optional[int] = None,
            udr_step: Optional[float] = None) -> int:
    source = run_dir / ('last.pt' if last else 'best.pt')
    if not source.is_file():
        source = run_dir / 'last.pt'
    if not source.is_file():
        print(f'error: no checkpoint in {run_dir}', file=sys.stderr)
        return 2
    model, metadata = load_checkpoint(source)
    metadata['exported_from'] = str(source)
    if valid_iters is not None:
        if valid_iters < 1:
            print(f'error: --valid-iters must be >= 1, got {valid_iters}', file=sys.stderr)
            return 2
        model.config = model.config.with_overrides(valid_iters=valid_iters)
    if udr_step is not None:
        if udr_step < 0:
            print(f'error: --udr-step must be >= 0, got {udr_step}', file=sys.stderr)
            return 2
        model.config = model.config.with_overrides(udr_step=udr_step)
    if bn_batches:
        try:
            used = _recompute_batch_norm(run_dir, model, metadata, bn_batches)
        except ValueError as exc:
            print(f'error: {exc}', file=sys.stderr)
            return 2
        metadata['batch_norm_statistics'] = (
            f'recomputed over the first {used} training batches at export')
        trained = metadata.get('train_config')
        if 'validation' in metadata and not (isinstance(trained, dict)
                                             and trained.get('bn_batches')):
            # Scored with the moving averages the recompute replaced.
            metadata['validation_before_recompute'] = metadata.pop('validation')
        print(f'BatchNorm statistics recomputed over {used} training batches')
    # The held-out real pair is evaluated on the float16 weights as shipped and only
    # recorded: the checkpoint was chosen on the synthetic validation set.
    staged = save_checkpoint(target.with_name(target.name + '.staged'), model,
                             metadata=metadata, half_precision=True)
    try:
        metadata['motorcycle'] = motorcycle_record(staged)
    finally:
        staged.unlink()
    save_checkpoint(target, model, metadata=metadata, half_precision=True)
    size_mb = target.stat().st_size / 1e6
    print(f'exported {source} -> {target} ({size_mb:.1f} MB)')
    record = metadata['motorcycle']
    print(f"Motorcycle (recorded, not used for selection): bad-2 {100 * record['bad2']:.1f} % "
          f"(SGBM {100 * record['sgbm_bad2']:.1f} %), EPE {record['epe']:.2f} "
          f"(SGBM {record['sgbm_epe']:.2f}), uncertainty AUC {record['auc']:.3f} "
          f"(oracle {record['oracle_auc']:.3f}, random {record['random_auc']:.3f})")
    return 0


def _recompute_batch_norm(run_dir: Path, model: torch.nn.Module, metadata: dict,
                          batches: int) -> int:
    """
    Recompute ``model``'s BatchNorm statistics as its run's trainer would; return the batches.

    :raises ValueError: when the checkpoint records no ``train_config``.
    """
    stored = metadata.get('train_config')
    if not isinstance(stored, dict):
        msg = 'the checkpoint records no train_config: its training data is unknown'
        raise ValueError(msg)
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    settings = {key: value for key, value in stored.items() if key in known}
    settings['crop'] = tuple(settings.get('crop', TrainConfig.crop))
    config = dataclasses.replace(TrainConfig(**settings), bn_batches=batches)
    train_set, _, _ = _synthetic_data(config)
    trainer = Trainer(config, run_dir, train_set, device='cpu')
    trainer.model.load_state_dict(model.state_dict())
    used = trainer.recompute_batch_norm()
    model.load_state_dict(trainer.model.state_dict())
    return used


if __name__ == '__main__':
    sys.exit(main())
