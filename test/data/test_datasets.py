"""Tests of the dataset readers on tiny files written into tmp_path."""

from pathlib import Path

import cv2
from dataset_files import MIDDLEBURY_CALIB
from dr_stereo_ros.data import datasets, formats
import numpy as np
import pytest
import torch


def _image(path: Path, shape=(6, 8), value: int = 0, gray: bool = False) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    image = np.full(shape if gray else shape + (3,), value, np.uint8)
    if not gray:
        image[..., 0] = 200  # red in RGB; written as BGR for OpenCV
    cv2.imwrite(str(path), image if gray else image[..., ::-1])
    return path


def _pfm(path: Path, array: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return formats.write_pfm(path, array)


def test_sceneflow_discovery_and_split(tmp_path):
    for split, seq in (('TRAIN', 'A/0000'), ('TEST', 'A/0001')):
        for side in ('left', 'right'):
            _image(tmp_path / 'FlyingThings3D/frames_finalpass' / split / seq / side / '0006.png')
        _pfm(tmp_path / 'FlyingThings3D/disparity' / split / seq / 'left/0006.pfm',
             np.full((6, 8), 4.5, np.float32))
    for side in ('left', 'right'):
        _image(tmp_path / 'Monkaa/frames_finalpass/a_rain_of_stones_x2' / side / '0000.png')
    _pfm(tmp_path / 'Monkaa/disparity/a_rain_of_stones_x2/left/0000.pfm',
         np.full((6, 8), 2.0, np.float32))
    train = datasets.SceneFlowDataset(tmp_path, split='train')
    assert [f.name for f in train.files] == ['FlyingThings3D/TRAIN/A/0000/left/0006',
                                             'Monkaa/a_rain_of_stones_x2/left/0000']
    test = datasets.SceneFlowDataset(tmp_path, split='test')
    assert len(test) == 1
    item = test[0]
    assert item['left'].shape == (3, 6, 8) and item['left'].dtype == torch.float32
    assert float(item['left'][0, 0, 0]) == 200.0  # RGB order
    assert torch.all(item['disparity'] == 4.5) and bool(item['valid'].all())
    with pytest.raises(FileNotFoundError, match='no SceneFlow'):
        datasets.SceneFlowDataset(tmp_path, render_pass='cleanpass')


def test_kitti_discovery_both_years(tmp_path):
    disparity = np.zeros((6, 8))
    disparity[2:, 3:] = 12.5
    for year, dirs in ((2015, ('image_2', 'image_3', 'disp_occ_0')),
                       (2012, ('colored_0', 'colored_1', 'disp_occ'))):
        base = tmp_path / str(year) / 'training'
        for d in dirs[:2]:
            _image(base / d / '000000_10.png')
            _image(base / d / '000000_11.png')  # no ground truth for _11
        (base / dirs[2]).mkdir()
        formats.write_kitti_disparity(base / dirs[2] / '000000_10.png', disparity)
        ds = datasets.KITTIDataset(tmp_path / str(year), year=year)
        assert len(ds) == 1
        item = ds[0]
        assert int(item['valid'].sum()) == 4 * 5
        assert torch.all(item['disparity'][item['valid']] == 12.5)
        assert torch.all(item['disparity'][~item['valid']] == 0.0)
    with pytest.raises(FileNotFoundError, match='disp_noc_0'):
        datasets.KITTIDataset(tmp_path / '2015', occlusion='noc')


def test_middlebury_and_eth3d_discovery(tmp_path):
    gt = np.full((6, 8), 30.0, np.float32)
    gt[0, :] = np.inf
    scene = tmp_path / 'mb' / 'Motorcycle-perfect'
    _image(scene / 'im0.png')
    _image(scene / 'im1.png')
    _pfm(scene / 'disp0.pfm', gt)
    (scene / 'calib.txt').write_text(MIDDLEBURY_CALIB.replace('2964', '8').replace('1988', '6'))
    pair = datasets.MiddleburyDataset(tmp_path / 'mb').read(0)
    assert pair.name == 'Motorcycle-perfect'
    assert pair.valid.sum() == 5 * 8 and np.all(np.isnan(pair.disparity[0]))
    assert pair.calibration.baseline == pytest.approx(0.193001)
    assert pair.metadata['ndisp'] == 270

    eth = tmp_path / 'eth3d'
    _image(eth / 'two_view_training/delivery_area_1l/im0.png', gray=True, value=90)
    _image(eth / 'two_view_training/delivery_area_1l/im1.png', gray=True, value=90)
    _pfm(eth / 'two_view_training_gt/delivery_area_1l/disp0GT.pfm', gt)
    mask = np.full((6, 8), 255, np.uint8)
    mask[:, :2] = 128  # occluded
    cv2.imwrite(str(eth / 'two_view_training_gt/delivery_area_1l/mask0nocc.png'), mask)
    everything = datasets.ETH3DDataset(eth).read(0)
    assert everything.left.shape == (6, 8, 3) and everything.left[0, 0, 1] == 90
    assert everything.valid.sum() == 40
    nocc = datasets.open_dataset('eth3d', eth, occlusion='noc').read(0)
    assert nocc.valid.sum() == 5 * 6
    with pytest.raises(FileNotFoundError, match='no ETH3D'):
        datasets.ETH3DDataset(eth / 'two_view_training_gt')
    with pytest.raises(ValueError, match='unknown dataset'):
        datasets.open_dataset('kitti', tmp_path)
    with pytest.raises(FileNotFoundError, match='not a directory'):
        datasets.open_dataset('middlebury', tmp_path / 'missing')
