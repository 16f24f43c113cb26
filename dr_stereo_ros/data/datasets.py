"""Readers for stereo datasets on disk: SceneFlow, KITTI 2012/2015, Middlebury 2014, ETH3D."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from .formats import (PathLike, read_image, read_kitti_disparity, read_middlebury_calibration,
                      read_pfm)
from .pair import StereoPair


# ------------------------------------------------------------------------ datasets


@dataclass(frozen=True)
class StereoFiles:
    """Files of one pair: name, left, right, disparity, optional mask and ``calib.txt``."""

    name: str
    left: Path
    right: Path
    disparity: Path
    mask: Optional[Path] = None
    calib: Optional[Path] = None


class StereoDataset(Dataset):
    """Base of the readers, a sorted :class:`StereoFiles` list; FileNotFoundError when empty."""

    def __init__(self, files: Sequence[StereoFiles], dataset: str) -> None:
        """Store the file list."""
        self.files: List[StereoFiles] = list(files)
        self.dataset = dataset

    def __len__(self) -> int:
        """Return the number of pairs."""
        return len(self.files)

    def read(self, index: int) -> StereoPair:
        """Read pair ``index`` as a :class:`StereoPair` (NaN: unknown); ValueError on sizes."""
        entry = self.files[index]
        left, right = read_image(entry.left), read_image(entry.right)
        disparity, valid = self._read_disparity(entry)
        calibration = None
        metadata: Dict[str, object] = {'dataset': self.dataset, 'left': str(entry.left)}
        if entry.calib is not None and entry.calib.is_file():
            calib = read_middlebury_calibration(entry.calib)
            calibration = calib.stereo_calibration()
            metadata['ndisp'] = calib.ndisp
        if left.shape != right.shape or left.shape[:2] != disparity.shape:
            msg = (f'{entry.name}: left {left.shape}, right {right.shape} and disparity '
                   f'{disparity.shape} sizes differ')
            raise ValueError(msg)
        return StereoPair(entry.name, left, right, disparity, valid, calibration, metadata)

    def __getitem__(self, index: int) -> Dict[str, torch.Tensor]:
        """Read pair ``index`` as the tensor dict of :func:`pair_to_tensors`."""
        return pair_to_tensors(self.read(index))

    def _read_disparity(self, entry: StereoFiles) -> Tuple[np.ndarray, np.ndarray]:
        disparity = read_pfm(entry.disparity)
        if disparity.ndim == 3:
            disparity = disparity[..., 0]
        valid = np.isfinite(disparity)
        return np.where(valid, disparity, np.nan).astype(np.float32), valid


def pair_to_tensors(pair: StereoPair) -> Dict[str, torch.Tensor]:
    """Return ``left``/``right`` (3, H, W), ``disparity`` (1, H, W, 0 if unknown) and ``valid``."""
    valid = pair.valid & np.isfinite(pair.disparity)
    disparity = np.where(valid, pair.disparity, 0.0).astype(np.float32)
    return {
        'left': torch.from_numpy(pair.left.transpose(2, 0, 1).astype(np.float32)),
        'right': torch.from_numpy(pair.right.transpose(2, 0, 1).astype(np.float32)),
        'disparity': torch.from_numpy(disparity)[None],
        'valid': torch.from_numpy(valid)[None],
    }


def _require(files: List[StereoFiles], what: str, root: Path, hint: str) -> List[StereoFiles]:
    if not files:
        msg = f'no {what} pairs found under {root}; expected {hint}'
        raise FileNotFoundError(msg)
    return files


def _root(root: PathLike) -> Path:
    root = Path(root).expanduser()
    if not root.is_dir():
        msg = f'dataset root {root} is not a directory'
        raise FileNotFoundError(msg)
    return root


class SceneFlowDataset(StereoDataset):
    """
    SceneFlow (FlyingThings3D, Driving, Monkaa) with PFM disparity.

    Layout: ``root/<Subset>/frames_<pass>/.../left/*.png``, sibling ``right`` folders,
    ``root/<Subset>/disparity/.../left/*.pfm``; 'test' is FlyingThings3D's ``TEST``.
    ValueError for a bad ``split``; FileNotFoundError when no pair is found.
    """

    def __init__(self, root: PathLike, *, split: str = 'train',
                 subsets: Sequence[str] = ('FlyingThings3D', 'Driving', 'Monkaa'),
                 render_pass: str = 'finalpass') -> None:
        """Find the pairs."""
        if split not in ('train', 'test'):
            msg = f"split must be 'train' or 'test', got {split!r}"
            raise ValueError(msg)
        root = _root(root)
        frames = f'frames_{render_pass}'
        dirs = [root] if (root / frames).is_dir() else \
            [root / s for s in subsets if (root / s / frames).is_dir()]
        files = []
        for subset in dirs:
            for left in sorted((subset / frames).rglob('left/*.png')):
                rel = left.relative_to(subset / frames)
                is_test = rel.parts[0].upper() == 'TEST'
                if (split == 'test') != is_test:
                    continue
                right = left.parent.parent / 'right' / left.name
                disparity = (subset / 'disparity' / rel).with_suffix('.pfm')
                if right.is_file() and disparity.is_file():
                    name = f'{subset.name}/{rel.with_suffix("").as_posix()}'
                    files.append(StereoFiles(name, left, right, disparity))
        hint = f'<Subset>/{frames}/.../left/*.png with <Subset>/disparity/.../left/*.pfm'
        super().__init__(_require(files, f'SceneFlow {split}', root, hint), 'sceneflow')


class KITTIDataset(StereoDataset):
    """
    KITTI 2012 or 2015 training pairs (``*_10.png``) with 16-bit PNG disparity.

    2015: ``training/image_2``, ``image_3``, ``disp_{occ,noc}_0``; 2012: ``colored_0``,
    ``colored_1``, ``disp_{occ,noc}``. ``occlusion``: 'all' or 'noc'. ValueError for bad
    options; FileNotFoundError when no pair is found.
    """

    def __init__(self, root: PathLike, *, year: int = 2015, occlusion: str = 'all') -> None:
        """Find the pairs."""
        if year not in (2012, 2015):
            msg = f'year must be 2012 or 2015, got {year}'
            raise ValueError(msg)
        if occlusion not in ('all', 'noc'):
            msg = f"occlusion must be 'all' or 'noc', got {occlusion!r}"
            raise ValueError(msg)
        root = _root(root)
        base = root / 'training' if (root / 'training').is_dir() else root
        kind = 'occ' if occlusion == 'all' else 'noc'
        if year == 2015:
            left_dir, right_dir, disp_dir = 'image_2', 'image_3', f'disp_{kind}_0'
        else:
            left_dir, right_dir, disp_dir = 'colored_0', 'colored_1', f'disp_{kind}'
        files = []
        for left in sorted((base / left_dir).glob('*_10.png')):
            right, disparity = base / right_dir / left.name, base / disp_dir / left.name
            if right.is_file() and disparity.is_file():
                files.append(StereoFiles(left.stem, left, right, disparity))
        hint = f'training/{left_dir}, {right_dir} and {disp_dir} with *_10.png files'
        super().__init__(_require(files, f'KITTI {year}', root, hint), f'kitti{year}')

    def _read_disparity(self, entry: StereoFiles) -> Tuple[np.ndarray, np.ndarray]:
        return read_kitti_disparity(entry.disparity)


class MiddleburyDataset(StereoDataset):
    """Middlebury 2014 scenes under ``root``: im0/im1.png, disp0[GT].pfm, calib.txt."""

    def __init__(self, root: PathLike) -> None:
        """Find the scenes."""
        root = _root(root)
        files = []
        for im0 in sorted(root.rglob('im0.png')):
            scene = im0.parent
            disparity = next((scene / n for n in ('disp0.pfm', 'disp0GT.pfm')
                              if (scene / n).is_file()), None)
            if (scene / 'im1.png').is_file() and disparity is not None:
                calib = scene / 'calib.txt'
                rel = scene.relative_to(root)
                name = scene.name if rel == Path('.') else rel.as_posix()
                files.append(StereoFiles(name, im0, scene / 'im1.png', disparity,
                                         calib=calib if calib.is_file() else None))
        super().__init__(_require(files, 'Middlebury', root,
                                  '<Scene>/im0.png, im1.png and disp0.pfm'), 'middlebury')


class ETH3DDataset(StereoDataset):
    """
    ETH3D two-view scenes: ``im0.png``, ``im1.png``; ``disp0GT.pfm``, ``mask0nocc.png``.

    Ground truth in the scene folder or ``two_view_training_gt/<scene>``; ``occlusion``
    'noc' keeps only mask 255. ValueError for a bad option; FileNotFoundError if none.
    """

    def __init__(self, root: PathLike, *, occlusion: str = 'all') -> None:
        """Find the scenes."""
        if occlusion not in ('all', 'noc'):
            msg = f"occlusion must be 'all' or 'noc', got {occlusion!r}"
            raise ValueError(msg)
        self.occlusion = occlusion
        root = _root(root)
        files = []
        for im0 in sorted(root.rglob('im0.png')):
            scene = im0.parent
            if not (scene / 'im1.png').is_file():
                continue
            gt_dirs = [scene, scene.parent.with_name(scene.parent.name + '_gt') / scene.name]
            gt = next((d for d in gt_dirs if (d / 'disp0GT.pfm').is_file()), None)
            if gt is None:
                continue
            mask = gt / 'mask0nocc.png'
            calib = scene / 'calib.txt'
            files.append(StereoFiles(scene.name, im0, scene / 'im1.png', gt / 'disp0GT.pfm',
                                     mask if mask.is_file() else None,
                                     calib if calib.is_file() else None))
        super().__init__(_require(files, 'ETH3D', root,
                                  '<scene>/im0.png, im1.png and disp0GT.pfm'), 'eth3d')

    def _read_disparity(self, entry: StereoFiles) -> Tuple[np.ndarray, np.ndarray]:
        disparity, valid = super()._read_disparity(entry)
        if self.occlusion == 'noc':
            if entry.mask is None:
                msg = f'{entry.name}: mask0nocc.png is missing, needed for occlusion="noc"'
                raise FileNotFoundError(msg)
            mask = cv2.imread(str(entry.mask), cv2.IMREAD_GRAYSCALE)
            valid &= mask == 255
            disparity = np.where(valid, disparity, np.nan).astype(np.float32)
        return disparity, valid


DATASETS = {
    'sceneflow': SceneFlowDataset,
    'kitti2015': lambda root, **kw: KITTIDataset(root, year=2015, **kw),
    'kitti2012': lambda root, **kw: KITTIDataset(root, year=2012, **kw),
    'middlebury': MiddleburyDataset,
    'eth3d': ETH3DDataset,
}


def open_dataset(name: str, root: PathLike, **kwargs) -> StereoDataset:
    """Open reader ``name`` of :data:`DATASETS` (ValueError if unknown) at ``root``."""
    if name not in DATASETS:
        msg = f'unknown dataset {name!r}; choose one of {", ".join(DATASETS)}'
        raise ValueError(msg)
    return DATASETS[name](root, **kwargs)
