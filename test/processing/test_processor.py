"""Tests of StereoProcessor: the network pair, depth, gating and the messages they lead to."""

import math
from types import SimpleNamespace

from dr_stereo_ros.geometry import depth_from_disparity, points_from_depth
from dr_stereo_ros.inference import StereoEstimator, StereoResult
from dr_stereo_ros.processing import (build_output_messages, GateMode, InputError, MessageClasses,
                                      Output, ProcessingSettings, Reason, StereoProcessor)
from dr_stereo_ros.processing.messages import decode_image, DecodedImage, encode_compressed
from dr_stereo_ros.processing.processor import gate_by_uncertainty, network_pair, pack_rgb
import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores
from stereo_messages import (camera_info, image_msg, MOTORCYCLE_B, MOTORCYCLE_DOFFS, MOTORCYCLE_F,
                             motorcycle_infos, textured_pair)


TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
CLASSES = MessageClasses.from_typestore(TYPESTORE)
H, W = 16, 96
STAMP = 1_234_000_000_567


class FakeEstimator:
    """Return a fixed disparity/uncertainty; record the settings it ran with."""

    def __init__(self, disparity, uncertainty):
        """Keep the maps to return."""
        self.disparity, self.uncertainty = disparity, uncertainty
        self.config = SimpleNamespace(max_disp=192)
        self.iterations, self.downscale = None, 1.0
        self.calls = []

    def estimate(self, left, right):
        """Return the stored maps."""
        self.calls.append((left.shape, right.shape, self.iterations, self.downscale))
        return StereoResult(self.disparity.copy(), self.uncertainty.copy(), {})


def ramp():
    """Return (H x W) ramps: disparity 0..70 px (matches inside the right view), U 0..1."""
    disparity = np.tile(np.linspace(0, 70, W, dtype=np.float32), (H, 1))
    uncertainty = np.tile(np.linspace(0, 1, H, dtype=np.float32)[:, None], (1, W))
    return disparity, uncertainty


def stereo_set(encoding='rgb8', infos=True):
    """Return (left, right, left_info, right_info) rosbags messages."""
    left, right = textured_pair(H, W, colour=encoding != 'mono8')
    lm = image_msg(CLASSES, left, encoding, STAMP, 'left_optical')
    rm = image_msg(CLASSES, right, encoding, STAMP, 'right_optical')
    li, ri = motorcycle_infos(CLASSES, H, W, STAMP) if infos else (None, None)
    return lm, rm, li, ri


def processor(**settings):
    """Return a processor over a FakeEstimator with the ramps."""
    return StereoProcessor(FakeEstimator(*ramp()), ProcessingSettings(**settings))


def test_motorcycle_depth_disparity_convention_and_gating():
    """Disparity is pre-adjusted (d + doffs); depth = f*B/(d + doffs); gating by U."""
    proc = processor(gate_mode=GateMode.THRESHOLD, uncertainty_threshold=0.5)
    result = proc.process(*stereo_set())
    raw, unc = ramp()
    np.testing.assert_allclose(result.disparity, raw + MOTORCYCLE_DOFFS, rtol=1e-6)
    expected = MOTORCYCLE_F * MOTORCYCLE_B / (raw.astype(np.float64) + MOTORCYCLE_DOFFS)
    np.testing.assert_allclose(result.depth, expected, rtol=1e-5)
    np.testing.assert_allclose(result.depth, MOTORCYCLE_F * MOTORCYCLE_B / result.disparity,
                               rtol=1e-5)
    gated = unc > 0.5
    assert 0 < gated.sum() < gated.size
    assert np.isnan(result.depth_filtered[gated]).all()
    np.testing.assert_array_equal(result.depth_filtered[~gated], result.depth[~gated])
    np.testing.assert_array_equal(result.uncertainty, unc)
    assert result.issues == () and result.skipped == {}
    assert result.outputs == frozenset(Output) - {Output.POINTS}


def test_error_rate_gate_keeps_the_most_certain_pixels_per_frame():
    """error_rate mode: the kept pixels' mean U is <= max_error_rate; modes switch."""
    raw, unc = ramp()  # U rises by row: 0, 1/15, ..., 1
    proc = processor(gate_mode=GateMode.ERROR_RATE, max_error_rate=0.1)
    result = proc.process(*stereo_set())
    kept = np.isfinite(result.depth_filtered)
    assert np.all(unc[kept] <= result.gate_threshold)
    assert np.all(unc[~kept] > result.gate_threshold)
    assert unc[kept].mean() == pytest.approx(0.1)  # the next row would overshoot
    assert unc[unc <= unc[~kept].min()].mean() > 0.11
    assert result.kept_fraction == pytest.approx(kept.mean()) and 0 < kept.mean() < 1
    assert result.gate_threshold == pytest.approx(3 / 15)  # rows 0-3: mean 0.1
    proc.settings = ProcessingSettings(gate_mode=GateMode.THRESHOLD, uncertainty_threshold=1.0)
    result = proc.process(*stereo_set())
    assert np.isfinite(result.depth_filtered).all() and result.gate_threshold == 1.0
    assert result.kept_fraction == 1.0
    with pytest.raises(ValueError, match='gate_mode'):
        ProcessingSettings(gate_mode='error_rate')
    with pytest.raises(ValueError, match='max_error_rate'):
        ProcessingSettings(max_error_rate=1.5)


def test_gate_warning_names_the_parameter_when_the_calibration_floor_keeps_nothing():
    """A map whose lowest probability exceeds the target: nothing passes, and it says so."""
    from dr_stereo_ros.inference.uncertainty_map import UncertaintyCalibration
    raw, unc = ramp()
    calibration = UncertaintyCalibration(u=(0.0, 1.0), p=(0.11, 1.0))
    estimator = FakeEstimator(raw, calibration(unc))
    proc = StereoProcessor(estimator, ProcessingSettings())
    assert proc.gate_warning() is None  # no calibration map: raw U, nothing to judge
    estimator.calibration = calibration
    warning = proc.gate_warning()
    assert 'never below 0.110' in warning and 'max_error_rate is 0.03' in warning
    assert 'set max_error_rate to 0.11 or more' in warning
    assert proc.process(*stereo_set()).kept_fraction == 0.0  # the warning is true
    proc.settings = ProcessingSettings(max_error_rate=0.15)
    assert proc.gate_warning() is None
    assert proc.process(*stereo_set()).kept_fraction > 0.0
    threshold = ProcessingSettings(gate_mode=GateMode.THRESHOLD, uncertainty_threshold=0.1)
    assert 'uncertainty_threshold is 0.1;' in proc.gate_warning(threshold)
    proc.settings = threshold
    assert proc.process(*stereo_set()).kept_fraction == 0.0
    assert proc.gate_warning(ProcessingSettings(gate_mode=GateMode.THRESHOLD)) is None


def test_messages_fields_headers_and_serialisation():
    """Every message carries the left header; DisparityImage fields are consistent."""
    result = processor(publish_points=True).process(*stereo_set())
    msgs = build_output_messages(result, CLASSES)
    assert set(msgs) == set(Output)
    for out, msg in msgs.items():
        assert msg.header.frame_id == 'left_optical', out
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1234, 567)
        TYPESTORE.serialize_cdr(msg, msg.__msgtype__)  # writable to a bag
    disp = msgs[Output.DISPARITY]
    assert disp.image.header.frame_id == 'left_optical'
    assert disp.image.encoding == '32FC1' and (disp.image.height, disp.image.width) == (H, W)
    assert disp.f == pytest.approx(MOTORCYCLE_F) and disp.t == pytest.approx(MOTORCYCLE_B)
    assert disp.min_disparity == pytest.approx(MOTORCYCLE_DOFFS)
    assert disp.max_disparity == pytest.approx(192 + MOTORCYCLE_DOFFS)
    assert 0 < disp.delta_d < 1e-4
    roi = disp.valid_window
    assert (roi.x_offset, roi.y_offset, roi.width, roi.height) == (0, 0, W, H)
    published = decode_image(disp.image).pixels
    np.testing.assert_array_equal(published, result.disparity)
    depth = decode_image(msgs[Output.DEPTH]).pixels
    np.testing.assert_allclose(depth, disp.f * disp.t / published, rtol=1e-5)
    for out in (Output.UNCERTAINTY, Output.DEPTH, Output.DEPTH_FILTERED):
        assert msgs[out].encoding == '32FC1' and msgs[out].step == 4 * W
    info = msgs[Output.DEPTH_INFO]
    np.testing.assert_array_equal(info.p, stereo_set()[2].p)
    assert (info.width, info.height) == (W, H)
    filtered_info = msgs[Output.DEPTH_FILTERED_INFO]  # each depth image has its own
    np.testing.assert_array_equal(filtered_info.p, info.p)
    assert filtered_info.header == info.header
    # Each depth image's calibration is the sibling camera_info of its topic (REP 118).
    for image, calibration in ((Output.DEPTH, Output.DEPTH_INFO),
                               (Output.DEPTH_FILTERED, Output.DEPTH_FILTERED_INFO)):
        assert calibration.value == image.value.rsplit('/', 1)[0] + '/camera_info'


def test_point_cloud_matches_gated_depth():
    """points2 is organised, xyz of depth_filtered plus the left image's colour."""
    result = processor(publish_points=True, gate_mode=GateMode.THRESHOLD,
                       uncertainty_threshold=0.5).process(*stereo_set())
    cloud = build_output_messages(result, CLASSES, [Output.POINTS])[Output.POINTS]
    assert (cloud.height, cloud.width, cloud.point_step) == (H, W, 16)
    assert [f.name for f in cloud.fields] == ['x', 'y', 'z', 'rgb']
    pts = np.frombuffer(cloud.data.tobytes(), dtype='<f4').reshape(H, W, 4)
    z = result.depth_filtered
    np.testing.assert_array_equal(np.isnan(pts[..., 2]), ~np.isfinite(z))
    v, u = 2, 5
    x_expected = (u - 40.0) * z[v, u] / MOTORCYCLE_F
    assert pts[v, u, 0] == pytest.approx(x_expected, rel=1e-5)
    assert pts[v, u, 1] == pytest.approx((v - 30.0) * z[v, u] / MOTORCYCLE_F, rel=1e-5)
    left_rgb = decode_image(stereo_set()[0]).pixels[v, u].astype(np.uint32)
    packed = int(pts[v, u, 3:4].view(np.uint32)[0])
    assert packed == (left_rgb[0] << 16 | left_rgb[1] << 8 | left_rgb[2])


def test_limits_and_max_disparity():
    """Disparities above max_disparity are invalid; depth limits give -Inf/+Inf."""
    f_b = MOTORCYCLE_F * MOTORCYCLE_B
    proc = processor(max_disparity=50.0, min_depth=2.5, max_depth=5.0)
    result = proc.process(*stereo_set())
    raw, _ = ramp()
    over = raw > 50.0
    assert np.isnan(result.disparity[over]).all() and np.isnan(result.depth[over]).all()
    assert (result.uncertainty[over] == 1.0).all()
    z = f_b / (raw.astype(np.float64) + MOTORCYCLE_DOFFS)
    assert (result.depth[(z > 5.0) & ~over] == np.inf).all()
    assert (result.depth[(z < 2.5) & ~over] == -np.inf).all()
    assert result.max_disparity == pytest.approx(50.0 + MOTORCYCLE_DOFFS)


@pytest.mark.parametrize('infos, reason', [
    ('missing', Reason.CAMERA_INFO_MISSING),
    ('fx_zero', Reason.FX_ZERO),
    ('zero_baseline', Reason.ZERO_BASELINE),
    ('wrong_size', Reason.INFO_SIZE_MISMATCH),
])
def test_bad_calibration_keeps_uncertainty_skips_disparity_and_depth(infos, reason):
    """Without a usable calibration only uncertainty comes out (a disparity needs f, T)."""
    left, right, li, ri = stereo_set()
    if infos == 'missing':
        li = ri = None
    elif infos == 'fx_zero':
        li = camera_info(CLASSES, H, W, fx=0.0)
    elif infos == 'zero_baseline':
        ri = camera_info(CLASSES, H, W)
    else:
        li, ri = motorcycle_infos(CLASSES, H + 1, W)
    result = processor().process(left, right, li, ri)
    assert [issue.reason for issue in result.issues] == [reason]
    assert result.skipped == {out: reason for out in
                              (Output.DISPARITY, Output.DEPTH, Output.DEPTH_INFO,
                               Output.DEPTH_FILTERED, Output.DEPTH_FILTERED_INFO)}
    assert result.outputs == {Output.UNCERTAINTY}
    assert result.disparity is None
    msgs = build_output_messages(result, CLASSES)
    assert set(msgs) == {Output.UNCERTAINTY}


@pytest.mark.parametrize('case, reason', [
    ('encoding', Reason.ENCODING_MISMATCH),
    ('size', Reason.SIZE_MISMATCH),
    ('unknown', Reason.UNKNOWN_ENCODING),
    ('empty', Reason.EMPTY_IMAGE),
    ('data', Reason.DATA_SIZE),
])
def test_unusable_images_raise(case, reason):
    """Pairs that cannot be processed raise InputError and run no network."""
    left, right, li, ri = stereo_set()
    l_px, r_px = textured_pair(H, W)
    if case == 'encoding':
        right = image_msg(CLASSES, r_px[..., 0].copy(), 'mono8', STAMP)
    elif case == 'size':
        right = image_msg(CLASSES, r_px[:-2], 'rgb8', STAMP)
    elif case == 'unknown':
        left.encoding = 'yuv422'
    elif case == 'empty':
        left = image_msg(CLASSES, l_px[:0], 'rgb8', STAMP)
    else:
        left = image_msg(CLASSES, l_px, 'rgb8', STAMP, step=3 * W + 1)
    proc = processor()
    with pytest.raises(InputError) as info:
        proc.process(left, right, li, ri)
    assert info.value.reason is reason
    assert proc.estimator.calls == []


def test_non_finite_pixels_are_masked():
    """Report NaN pixels (32FC1) and invalidate their disparities, left and right."""
    left, right = (p[..., 1].astype(np.float32) / 255 for p in textured_pair(H, W))
    left[3, 4] = np.nan
    right[6, 10] = np.inf
    li, ri = motorcycle_infos(CLASSES, H, W, STAMP)
    fake = FakeEstimator(np.full((H, W), 2.0, np.float32), np.zeros((H, W), np.float32))
    proc = StereoProcessor(fake)
    result = proc.process(image_msg(CLASSES, left, '32FC1', STAMP),
                          image_msg(CLASSES, right, '32FC1', STAMP), li, ri)
    assert [i.reason for i in result.issues] == [Reason.NON_FINITE_PIXELS]
    invalid = np.isnan(result.disparity)
    assert invalid[3, 4] and invalid[6, 12]  # right (6, 10) is seen from left x = 12
    assert invalid.sum() == 2
    assert result.uncertainty[3, 4] == 1.0 and np.isnan(result.depth[6, 12])


def test_lazy_outputs_and_settings_reach_the_estimator():
    """Only what is asked is computed; iterations/downscale are applied per set."""
    proc = processor(iterations=3, downscale=0.5)
    only_info = proc.process(*stereo_set(), outputs=[Output.DEPTH_INFO])
    assert proc.estimator.calls == [] and only_info.outputs == {Output.DEPTH_INFO}
    only_disp = proc.process(*stereo_set(), outputs=[Output.DISPARITY])
    assert only_disp.depth is None and only_disp.left_info is None
    assert proc.estimator.calls == [((H, W, 3), (H, W, 3), 3, 0.5)]
    proc.settings = ProcessingSettings(iterations=0)
    proc.process(*stereo_set(), outputs=[Output.UNCERTAINTY])
    assert proc.estimator.calls[-1][2:] == (None, 1.0)
    assert proc.max_disparity() == 192.0
    assert proc.max_disparity(ProcessingSettings(downscale=0.5)) == 384.0
    with pytest.raises(TypeError):
        proc.settings = {'iterations': 2}


def test_real_network_raw_and_compressed():
    """A real (random) lite network: mono8 and png-compressed rgb8, outputs full size."""
    estimator = StereoEstimator(device='cpu', iterations=1)
    proc = StereoProcessor(estimator, ProcessingSettings(iterations=1, downscale=0.5))
    left, right, li, ri = stereo_set('mono8')
    result = proc.process(left, right, li, ri)
    assert result.disparity.shape == (H, W) and result.uncertainty.shape == (H, W)
    assert np.isfinite(result.disparity).all()
    assert ((0 <= result.uncertainty) & (result.uncertainty <= 1)).all()
    l_px, r_px = textured_pair(H, W)
    compressed = []
    for px in (l_px, r_px):
        fmt, data = encode_compressed(px, 'rgb8', 'png')
        compressed.append(SimpleNamespace(
            header=left.header, format=fmt, data=np.frombuffer(data, np.uint8)))
    result = proc.process(*compressed, li, ri)
    assert result.depth.shape == (H, W) and result.header.frame_id == 'left_optical'
    expected = MOTORCYCLE_F * MOTORCYCLE_B / result.disparity.astype(np.float64)
    np.testing.assert_allclose(result.depth, expected, rtol=1e-5)


def test_failed_and_unmeasurable_matches():
    """A negative disparity is invalid; a match left of the right view is doubtful."""
    disparity = np.full((H, W), 10.0, np.float32)
    disparity[2, 40] = -0.5
    fake = FakeEstimator(disparity, np.zeros((H, W), np.float32))
    result = StereoProcessor(fake, ProcessingSettings(
        gate_mode=GateMode.THRESHOLD, uncertainty_threshold=0.5)).process(
        *stereo_set())
    assert np.isnan(result.disparity[2, 40]) and np.isnan(result.depth[2, 40])
    assert result.uncertainty[2, 40] == 1.0
    # Columns 0..9 match x - 10 < 0: outside the right image, never measured.
    band = np.zeros((H, W), bool)
    band[:, :10] = True
    band[2, 40] = True
    np.testing.assert_array_equal(result.uncertainty == 1.0, band)
    assert np.isfinite(result.depth[:, :10]).all()
    assert np.isnan(result.depth_filtered[band]).all()
    assert np.isfinite(result.depth_filtered[~band]).all()


def test_positive_principal_offset_bounds_the_valid_disparities():
    """With cx_l > cx_r a raw disparity below the offset is beyond infinity: invalid."""
    offset = 5.0
    left, right, _, _ = stereo_set()
    li = camera_info(CLASSES, H, W, cx=40.0 + offset, stamp_ns=STAMP)
    ri = camera_info(CLASSES, H, W, cx=40.0, tx=-MOTORCYCLE_F * MOTORCYCLE_B,
                     stamp_ns=STAMP, frame_id='right_optical')
    result = processor().process(left, right, li, ri)
    raw, _ = ramp()
    below = raw < offset
    assert 0 < below.sum() < below.size
    assert np.isnan(result.disparity[below]).all() and np.isnan(result.depth[below]).all()
    assert (result.uncertainty[below] == 1.0).all()
    np.testing.assert_allclose(result.disparity[~below], raw[~below] - offset, rtol=1e-6)
    assert (result.disparity[~below] >= result.min_disparity).all()
    assert result.min_disparity == 0.0
    assert result.max_disparity == pytest.approx(192.0 - offset)


def test_no_network_run_when_nothing_can_be_published():
    """Without a calibration and with only disparity/depth wanted, nothing runs."""
    left, right, _, _ = stereo_set()
    proc = processor()
    result = proc.process(left, right, None, None,
                          outputs={Output.DISPARITY, Output.DEPTH})
    assert proc.estimator.calls == []
    assert result.outputs == frozenset()
    assert set(result.skipped) == {Output.DISPARITY, Output.DEPTH}


RNG = np.random.default_rng(7)


def _pair(left, right, encoding):
    return network_pair(DecodedImage(left, encoding), DecodedImage(right, encoding))


@pytest.mark.parametrize('encoding, channels', [('bgr8', 3), ('bgra8', 4)])
def test_bgr_encodings_become_rgb(encoding, channels):
    rgb = RNG.integers(0, 256, (4, 5, 3), dtype=np.uint8)
    pixels = rgb[..., ::-1]
    if channels == 4:
        pixels = np.concatenate([pixels, np.full((4, 5, 1), 9, np.uint8)], axis=2)
    pair = _pair(pixels, pixels.copy(), encoding)
    assert pair.left.shape == (4, 5, 3) and pair.left.dtype == np.uint8
    np.testing.assert_array_equal(pair.left, rgb)
    np.testing.assert_array_equal(pair.right, rgb)
    assert pair.issue is None and pair.left_invalid is None


def test_rgba_drops_alpha_and_mono8_stays_mono():
    rgba = RNG.integers(0, 256, (3, 4, 4), dtype=np.uint8)
    np.testing.assert_array_equal(_pair(rgba, rgba, 'rgba8').left, rgba[..., :3])
    mono = RNG.integers(0, 256, (3, 4), dtype=np.uint8)
    pair = _pair(mono, mono, 'mono8')
    np.testing.assert_array_equal(pair.left, mono)
    np.testing.assert_array_equal(pair.left_rgb(), np.repeat(mono[..., None], 3, axis=2))


def test_mono16_uses_one_scale_for_both_images():
    """The pair's peak maps to 255 in both images, so matching intensities stay equal."""
    left = np.array([[0, 500, 1000]], np.uint16)
    right = np.array([[0, 1000, 2000]], np.uint16)
    pair = _pair(left, right, 'mono16')
    np.testing.assert_array_equal(pair.left, [[0, 64, 128]])  # 500/2000 * 255 = 63.75
    np.testing.assert_array_equal(pair.right, [[0, 128, 255]])
    dark = _pair(np.zeros((1, 2), np.uint16), np.zeros((1, 2), np.uint16), 'mono16')
    np.testing.assert_array_equal(dark.left, [[0, 0]])  # no division by a zero peak


def test_32fc1_scales_the_pairs_finite_range_and_masks_nan():
    left = np.array([[-1.0, 1.0, np.nan]], np.float32)
    right = np.array([[3.0, np.inf, 0.0]], np.float32)
    pair = _pair(left, right, '32FC1')
    # finite range [-1, 3] -> [0, 255]; 1.0 -> 127.5 -> 128; 0.0 -> 63.75 -> 64
    np.testing.assert_array_equal(pair.left, [[0, 128, 0]])
    np.testing.assert_array_equal(pair.right, [[255, 0, 64]])
    np.testing.assert_array_equal(pair.left_invalid, [[False, False, True]])
    np.testing.assert_array_equal(pair.right_invalid, [[False, True, False]])
    assert pair.issue.reason is Reason.NON_FINITE_PIXELS
    assert '1 left and 1 right' in pair.issue.message


def test_32fc1_constant_pair_is_black_and_finite_pair_has_no_issue():
    flat = np.full((2, 2), 0.5, np.float32)
    pair = _pair(flat, flat, '32FC1')
    np.testing.assert_array_equal(pair.left, np.zeros((2, 2), np.uint8))
    assert pair.issue is None and pair.left_invalid is None and pair.right_invalid is None


@pytest.mark.parametrize('side', ['left', 'right'])
def test_32fc1_without_a_finite_pixel_is_refused(side):
    bad = np.full((2, 2), np.nan, np.float32)
    good = np.ones((2, 2), np.float32)
    left, right = (bad, good) if side == 'left' else (good, bad)
    with pytest.raises(InputError, match=f'{side} image has no finite pixel') as error:
        _pair(left, right, '32FC1')
    assert error.value.reason is Reason.NON_FINITE_PIXELS


def test_mismatched_pairs_are_refused_with_their_reason():
    mono = np.zeros((2, 3), np.uint8)
    with pytest.raises(InputError, match='left image is mono8 but right image is rgb8') as e:
        network_pair(DecodedImage(mono, 'mono8'),
                     DecodedImage(np.zeros((2, 3, 3), np.uint8), 'rgb8'))
    assert e.value.reason is Reason.ENCODING_MISMATCH
    with pytest.raises(InputError, match='left image is 3x2 but right image is 4x2') as e:
        _pair(mono, np.zeros((2, 4), np.uint8), 'mono8')
    assert e.value.reason is Reason.SIZE_MISMATCH
    with pytest.raises(InputError) as e:
        _pair(np.zeros((0, 3), np.uint8), np.zeros((0, 3), np.uint8), 'mono8')
    assert e.value.reason is Reason.EMPTY_IMAGE


def test_motorcycle_depth_uses_principal_offset():
    """Z = f*B/(d - (cx_l - cx_r)) = f*B/(d + doffs), not f*B/d."""
    d = np.array([[0.0, 10.0, 50.5, 120.0]], np.float32)
    depth = depth_from_disparity(d, MOTORCYCLE_F, MOTORCYCLE_B,
                                 principal_offset=-MOTORCYCLE_DOFFS)
    expected = MOTORCYCLE_F * MOTORCYCLE_B / (d.astype(np.float64) + MOTORCYCLE_DOFFS)
    np.testing.assert_allclose(depth, expected, rtol=1e-6)
    assert depth.dtype == np.float32
    assert depth[0, 0] == pytest.approx(6.1773, abs=1e-3)


def test_rep117_special_values():
    """Give NaN for invalid or beyond infinity, +Inf at infinity or too far, -Inf too close."""
    d = np.array([np.nan, np.inf, -1.0, 0.0, 2.0, 20.0, 200.0], np.float32)
    depth = depth_from_disparity(d, 100.0, 0.1, min_depth=0.1, max_depth=4.0)
    # f*B = 10: d=2 -> 5 m (> max), d=20 -> 0.5 m, d=200 -> 0.05 m (< min)
    assert math.isnan(depth[0]) and math.isnan(depth[1])
    # A negative parallax is a failed match, never "free space".
    assert math.isnan(depth[2]) and depth[3] == np.inf
    assert depth[4] == np.inf
    assert depth[5] == pytest.approx(0.5)
    assert depth[6] == -np.inf


def test_offset_decides_infinity_and_failed_matches():
    """With cx_l > cx_r, d == offset is at infinity and d < offset is invalid."""
    d = np.array([3.0, 5.0, 7.0], np.float32)
    depth = depth_from_disparity(d, 100.0, 0.1, principal_offset=5.0)
    assert math.isnan(depth[0]) and depth[1] == np.inf
    assert depth[2] == pytest.approx(5.0)


def test_bad_arguments():
    """Non-positive f*B and inverted limits are errors."""
    d = np.ones((2, 2), np.float32)
    with pytest.raises(ValueError):
        depth_from_disparity(d, 0.0, 0.1)
    with pytest.raises(ValueError):
        depth_from_disparity(d, 100.0, 0.1, min_depth=5.0, max_depth=1.0)


def test_gating():
    """Pixels above the threshold (or with NaN uncertainty) become NaN."""
    depth = np.array([1.0, 2.0, np.inf, 4.0], np.float32)
    unc = np.array([0.1, 0.6, 0.2, np.nan], np.float32)
    out = gate_by_uncertainty(depth, unc, 0.5)
    assert out[0] == 1.0 and out[2] == np.inf
    assert np.isnan(out[1]) and np.isnan(out[3])
    np.testing.assert_array_equal(gate_by_uncertainty(depth[:3], unc[:3], 1.0), depth[:3])
    # A pixel exactly at the threshold is kept (<=), as the gating table counts it.
    at = gate_by_uncertainty(depth[:2], np.array([0.5, 0.5000001], np.float32), 0.5)
    assert at[0] == 1.0 and np.isnan(at[1])


def test_points_geometry():
    """X = (u - cx) Z / fx, Y = (v - cy) Z / fy; non-finite depth gives NaN points."""
    depth = np.full((3, 4), 2.0, np.float32)
    depth[0, 0], depth[1, 1] = np.nan, np.inf
    pts = points_from_depth(depth, fx=100.0, fy=50.0, cx=1.0, cy=1.0)
    assert pts.shape == (3, 4, 3)
    np.testing.assert_allclose(pts[2, 3], [(3 - 1) * 2 / 100, (2 - 1) * 2 / 50, 2.0])
    assert np.isnan(pts[0, 0]).all() and np.isnan(pts[1, 1]).all()


def test_pack_rgb():
    """PCL packing puts R in bits 16-23, G in 8-15, B in 0-7."""
    packed = pack_rgb(np.array([[[1, 2, 3]]], np.uint8))
    assert packed.dtype == np.float32
    assert int(packed.view(np.uint32)[0, 0]) == 0x010203
