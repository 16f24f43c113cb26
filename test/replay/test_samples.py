"""
The committed sample bags, their regeneration, and the rosbag reference tests.

(a) offline replay of each bag reproduces ``bags/references/<bag>.npz``;
(c) the Motorcycle bag's depth and the synthetic bag's disparity meet absolute
    accuracy bounds against their GT.
(b), the same through the live node, is test_replay_live.py.
"""

import hashlib
from pathlib import Path

from dr_stereo_ros.data.motorcycle import load_motorcycle, MOTORCYCLE_CALIBRATION
from dr_stereo_ros.inference import BUNDLED_WEIGHTS
from dr_stereo_ros.processing import load_parameters_file, settings_from_parameters
from dr_stereo_ros.processing.messages import decode_image
from dr_stereo_ros.replay import replay_bag
from dr_stereo_ros.replay.bag import jazzy_typestore
from dr_stereo_ros.replay.references import (compare_to_reference, load_reference,
                                             read_output_images, TOLERANCES)
from make_sample_bags import (GT_TOPIC, make_sample_bags, MOTORCYCLE, SAMPLE_BAGS, SYNTHETIC,
                              SYNTHETIC_CALIBRATION)
import numpy as np
import pytest
from rosbags.rosbag2 import Reader

ROOT = Path(__file__).resolve().parents[2]
BAGS = ROOT / 'bags'
REFRESH = 'python scripts/make_sample_bags.py --references'
#: Median |Z - Z_gt| (m) on pixels with GT, Motorcycle bag at its fixed settings.
#: Measured 0.057 m with the bundled weights of run 9 (step 3,000), 0.053 m with run
#: 8's, 0.054 m with run 6's, 0.081 m with run 5's and 0.066 m with run 3's
#: (bags/README.md); the first
#: weights gave 1.20 m, random weights 1.9 m, ignoring doffs (f*B/d) 11.9 m. The scene
#: is at 2.2-4.6 m (median 2.76). Tighten as the weights improve (bags/README.md).
MOTORCYCLE_MEDIAN_DEPTH_ERROR_M = 0.1
#: Mean over the synthetic bag's frames of the replayed disparity's bad-2 (holes are
#: errors) and EPE (published pixels) against the bag's own GT (/gt/disparity).
#: Measured with run 9's weights: bad-2 11.3 % (3.4-18.8 % per frame), EPE 1.02 px;
#: a random network is near 100 %.
SYNTHETIC_MEAN_BAD2 = 0.2
SYNTHETIC_MEAN_EPE_PX = 1.5


def raw_messages(path):
    """Return {topic: [(log time, type, raw bytes)]} of a bag."""
    out = {}
    with Reader(path) as reader:
        for conn, log_time, data in reader.messages():
            out.setdefault(conn.topic, []).append((log_time, conn.msgtype, bytes(data)))
    return out


def test_bags_are_small_and_hold_what_the_readme_says():
    """Topics, types, frames and calibration of both bags; at most 10 MB in all."""
    total = sum(p.stat().st_size for p in BAGS.rglob('*') if p.is_file())
    assert total <= 10_000_000, total
    typestore = jazzy_typestore()
    moto = raw_messages(MOTORCYCLE.path(BAGS))
    assert sorted(moto) == ['/stereo/left/camera_info', '/stereo/left/image_rect/compressed',
                            '/stereo/right/camera_info', '/stereo/right/image_rect/compressed']
    assert all(len(items) == MOTORCYCLE.frames for items in moto.values())
    assert next((MOTORCYCLE.path(BAGS)).glob('*.mcap'))
    left = typestore.deserialize_cdr(moto['/stereo/left/camera_info'][0][2],
                                     'sensor_msgs/msg/CameraInfo')
    right = typestore.deserialize_cdr(moto['/stereo/right/camera_info'][0][2],
                                      'sensor_msgs/msg/CameraInfo')
    cal = MOTORCYCLE_CALIBRATION
    assert (left.width, left.height) == (741, 500)
    assert right.p[3] == pytest.approx(-cal.fx * cal.baseline)
    assert right.p[2] - left.p[2] == pytest.approx(31.086)
    image = typestore.deserialize_cdr(moto['/stereo/left/image_rect/compressed'][0][2],
                                      'sensor_msgs/msg/CompressedImage')
    assert 'png' in image.format
    np.testing.assert_array_equal(decode_image(image).pixels, load_motorcycle().left)

    synth = raw_messages(SYNTHETIC.path(BAGS))
    assert next((SYNTHETIC.path(BAGS)).glob('*.db3'))
    assert sorted(synth) == [GT_TOPIC, '/stereo/left/camera_info', '/stereo/left/image_rect',
                             '/stereo/right/camera_info', '/stereo/right/image_rect']
    assert all(len(items) == SYNTHETIC.frames for items in synth.values())
    gt = typestore.deserialize_cdr(synth[GT_TOPIC][0][2], 'sensor_msgs/msg/Image')
    assert (gt.encoding, gt.height, gt.width) == ('32FC1', 160, 224)
    assert SYNTHETIC_CALIBRATION.doffs == 0.0


def test_sample_bags_regenerate_identically(tmp_path):
    """The generator reproduces the committed bags message for message, byte for byte."""
    make_sample_bags(tmp_path)
    for sample in SAMPLE_BAGS:
        assert raw_messages(sample.path(tmp_path)) == raw_messages(sample.path(BAGS)), \
            sample.name


def _sha256(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.fixture(scope='module')
def replayed(tmp_path_factory):
    """Replay each sample bag with its parameters file; return {name: frames}."""
    if not BUNDLED_WEIGHTS.is_file():
        pytest.skip(f'no bundled weights at {BUNDLED_WEIGHTS}: references need them')
    out = {}
    for sample in SAMPLE_BAGS:
        config = settings_from_parameters(load_parameters_file(sample.params(BAGS)))
        output = tmp_path_factory.mktemp(sample.name) / 'out'
        report = replay_bag(sample.path(BAGS), output, config=config)
        assert report.processed == sample.frames and report.skipped == {}
        out[sample.name] = read_output_images(output, report.output_namespace)
    return out


@pytest.mark.parametrize('sample', SAMPLE_BAGS, ids=lambda s: s.name)
def test_offline_replay_reproduces_the_references(replayed, sample):
    """Disparity, uncertainty and depth agree with the stored references."""
    reference = load_reference(sample.reference(BAGS))
    if reference.metadata['weights_sha256'] != _sha256(BUNDLED_WEIGHTS):
        pytest.fail(f'{sample.reference(BAGS)} was made with other weights than '
                    f'{BUNDLED_WEIGHTS}; refresh the references: {REFRESH}')
    assert reference.metadata['params'] == load_parameters_file(sample.params(BAGS)), REFRESH
    scores = compare_to_reference(replayed[sample.name], reference)
    for name, per_frame in scores.items():
        for stamp, agreement in per_frame.items():
            assert agreement >= TOLERANCES[name].min_fraction, (name, stamp, agreement)


def test_motorcycle_frames_are_identical(replayed):
    """
    The bag repeats one pair: every frame's outputs agree (no state leaks between sets).

    Not bit-for-bit: multithreaded CPU kernels may sum in another order from one call
    to the next (seen: 1e-5 relative in 2-thread oneDNN convolutions), so the frames
    must agree to far below any real difference, and NaN where NaN.
    """
    frames = replayed['motorcycle']
    for name, by_stamp in frames.items():
        first, *others = [by_stamp[s] for s in MOTORCYCLE.stamps()]
        for other in others:
            np.testing.assert_allclose(other, first, rtol=1e-4, atol=2e-3, equal_nan=True,
                                       err_msg=name)


def test_motorcycle_depth_accuracy(replayed):
    """Median absolute depth error against the GT depth f*B/(d + doffs) is bounded."""
    pair = load_motorcycle()
    gt_depth = pair.calibration.depth_from_disparity(pair.disparity)
    depth = replayed['motorcycle']['depth'][MOTORCYCLE.stamps()[0]]
    both = pair.valid & np.isfinite(gt_depth)
    predicted = both & np.isfinite(depth)
    assert predicted.sum() >= 0.9 * both.sum()
    error = np.abs(depth[predicted].astype(np.float64) - gt_depth[predicted])
    median = float(np.median(error))
    assert median < MOTORCYCLE_MEDIAN_DEPTH_ERROR_M, median


def test_synthetic_disparity_accuracy(replayed):
    """The replayed disparity against the synthetic bag's exact GT, frame by frame."""
    typestore = jazzy_typestore()
    gt = {}
    for _, msgtype, data in raw_messages(SYNTHETIC.path(BAGS))[GT_TOPIC]:
        msg = typestore.deserialize_cdr(data, msgtype)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        gt[stamp] = np.array(decode_image(msg).pixels, np.float64)
    disparity = replayed['synthetic']['disparity']
    assert sorted(gt) == sorted(disparity) == SYNTHETIC.stamps()
    bad2, epe, density = [], [], []
    for stamp, truth in gt.items():
        error = np.abs(disparity[stamp].astype(np.float64) - truth)
        finite = np.isfinite(error)
        bad2.append(float(np.mean(~finite | (error > 2.0))))  # a hole is an error
        epe.append(float(np.mean(error[finite])))
        density.append(float(np.mean(finite)))
    assert np.mean(bad2) < SYNTHETIC_MEAN_BAD2, bad2
    assert np.mean(epe) < SYNTHETIC_MEAN_EPE_PX, epe
    assert min(density) > 0.9, density
