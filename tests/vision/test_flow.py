"""Feature tracking and the flow velocity estimator on images of a textured ground.

Images are made here, independently of the simulator: a warp by a known
homography for the tracker, and a ray-cast of the ground plane through the
distorted lens for the estimator; the covariance is checked on the
simulator's frames (motion blur, sensor noise), against the truth.
"""

from collections.abc import Callable
from functools import lru_cache

import cv2
import numpy as np
import pytest
from scipy import stats
from scipy.spatial.transform import Rotation

from quadland.camera import CameraModel, crazyflie_fx798t, vrep_512
from quadland.errors import InputDataError
from quadland.geometry import FloatArray, camera_pose_in_world, euler_to_matrix
from quadland.messages import FlowVelocity
from quadland.sim.render import RenderConfig, Renderer
from quadland.sim.world import GroundConfig, World, WorldConfig
from quadland.vision.flow import (
    FeatureTracker,
    FlowConfig,
    FlowEstimator,
    camera_height_above_ground,
    lens_jacobian,
    patch_mosaic,
)
from quadland.vision.homography import NoEstimate

#: Ground texture: 2 mm texels, 2048 × 2048 (4.1 m square), centred on the origin.
TEXEL_M = 0.002
TEXTURE_SIDE = 2048


@lru_cache(maxsize=1)
def ground_texture() -> np.ndarray:
    """Seeded multi-scale texture (uint8): blurred noise at three scales, mirrored beyond."""
    rng = np.random.default_rng(42)
    total = np.zeros((TEXTURE_SIDE, TEXTURE_SIDE), np.float32)
    for sigma, weight in ((24.0, 1.0), (6.0, 0.8), (1.5, 0.6)):
        layer = cv2.GaussianBlur(rng.standard_normal(total.shape).astype(np.float32), (0, 0), sigma)
        total += weight * layer / layer.std()
    return cv2.normalize(total, None, 10, 245, cv2.NORM_MINMAX).astype(np.uint8)


def tracker_frame() -> np.ndarray:
    """A 512×512 frame of the texture's first 1024 px (area-averaged): the trackers' scene."""
    return cv2.resize(ground_texture()[:1024, :1024], (512, 512), interpolation=cv2.INTER_AREA)


def camera_rays(camera: CameraModel) -> np.ndarray:
    """Homogeneous undistorted rays [x, y, 1] of every pixel."""
    rays = camera.pixel_rays()
    return np.dstack([rays, np.ones(rays.shape[:2])])


def render_ground(
    camera: CameraModel, rotation_wc: FloatArray, position_wc: FloatArray
) -> np.ndarray:
    """The ground z = 0 seen by the camera at (R_WC, p_WC); black beyond the lens' fold.

    Beyond its 4.1 m the texture is mirrored, so the ground never ends.
    """
    rays = camera_rays(camera)
    directions = rays @ rotation_wc.T
    scale = -position_wc[2] / directions[..., 2]
    x = position_wc[0] + scale * directions[..., 0]
    y = position_wc[1] + scale * directions[..., 1]
    map_u = (x / TEXEL_M + 0.5 * TEXTURE_SIDE - 0.5).astype(np.float32)
    map_v = (-y / TEXEL_M + 0.5 * TEXTURE_SIDE - 0.5).astype(np.float32)
    invalid = ~np.isfinite(map_u) | ~np.isfinite(map_v) | (scale <= 0)
    map_u[invalid], map_v[invalid] = 0.0, 0.0
    image = cv2.remap(
        ground_texture(), map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
    )
    image[invalid] = 0
    return image


def body_pose(
    t: float, position: FloatArray, velocity: FloatArray, rotation: FloatArray, rate: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Constant world velocity and constant body rate: (R_WB, p_WB) at t."""
    return rotation @ Rotation.from_rotvec(rate * t).as_matrix(), position + velocity * t


def test_tracker_follows_a_known_homography() -> None:
    camera = vrep_512()
    image = tracker_frame()
    homography = np.array([[1.01, 0.012, 3.2], [-0.008, 0.995, -2.1], [1.5e-5, -1e-5, 1.0]])
    warped = cv2.warpPerspective(image, homography, (512, 512), flags=cv2.INTER_LINEAR)
    tracker = FeatureTracker(camera)
    first = tracker.track(image)
    assert len(first.previous) == 0 and len(first.current) == 0
    assert 75 <= tracker.n_tracked <= 80
    tracks = tracker.track(warped)
    previous, current = tracks.previous, tracks.current
    assert len(current) >= 60
    assert len(np.unique(tracks.ids)) == len(tracks.ids)
    to_pixels = camera.normalized_to_pixels
    expected = cv2.perspectiveTransform(to_pixels(previous).reshape(-1, 1, 2), homography)
    error = np.linalg.norm(to_pixels(current) - expected.reshape(-1, 2), axis=1)
    assert np.median(error) < 0.05
    assert np.max(error) < 0.3


def test_detected_features_are_spread_over_the_image() -> None:
    """Even with texture only in one quarter strongly contrasted, every grid cell gets features."""
    camera = vrep_512()
    image = tracker_frame()
    image = image.astype(np.float32)
    image[:256, :256] = 128 + 3.0 * (image[:256, :256] - 128)
    image = np.clip(image, 0, 255).astype(np.uint8)
    config = FlowConfig(grid_columns=4, grid_rows=4)
    tracker = FeatureTracker(camera, config)
    tracker.track(image)
    rays = tracker.track(image).current
    pixels = camera.normalized_to_pixels(rays)
    cells = (pixels[:, 1] // 128).astype(int) * 4 + (pixels[:, 0] // 128).astype(int)
    counts = np.bincount(cells, minlength=16)
    assert np.all(counts >= 3), counts
    plain = cv2.goodFeaturesToTrack(image, 80, 0.05, 10, blockSize=3).reshape(-1, 2)
    plain_cells = (plain[:, 1] // 128).astype(int) * 4 + (plain[:, 0] // 128).astype(int)
    assert np.count_nonzero(np.bincount(plain_cells, minlength=16) == 0) > 0  # what spreading fixes


def test_tracker_never_uses_points_beyond_the_lens_fold() -> None:
    camera = crazyflie_fx798t()
    rotation_wc, position_wc = camera_pose_in_world(
        np.eye(3), [0.0, 0.0, 1.0], camera.rotation_body_camera, camera.translation_body_camera
    )
    image = render_ground(camera, rotation_wc, position_wc)
    tracker = FeatureTracker(camera)
    tracker.track(image)
    tracks = tracker.track(image)
    previous, current = tracks.previous, tracks.current
    assert len(current) >= 60
    assert np.all(np.isfinite(current))
    radius = np.hypot(current[:, 0], current[:, 1])
    assert np.all(radius < camera.fold_radius[0])
    np.testing.assert_allclose(previous, current, atol=1e-3 / camera.fx)


def fly(
    camera: CameraModel,
    velocity_world: FloatArray,
    rate_body: FloatArray,
    frames: int,
    config: FlowConfig | None = None,
    start: tuple[float, float, float] = (0.1, -0.2, 0.8),
    attitude: tuple[float, float, float] = (0.05, -0.08, 0.3),
    renderer: Renderer | None = None,
    gyro_noise_std: float = 0.0,
) -> tuple[list[FlowVelocity | NoEstimate], list[FloatArray]]:
    """Estimates along constant-velocity, constant-rate motion at 30 Hz, and the true body
    velocity (in {B}) at each estimate's time.

    Frames come from :func:`render_ground`, or from the simulator's ``renderer``
    (its exposure samples, noise). The gyro is the true rate plus seeded white
    noise of ``gyro_noise_std`` (rad/s per axis).
    """
    estimator = FlowEstimator(camera, config)
    rotation0, position0 = euler_to_matrix(*attitude), np.array(start)
    rng = np.random.default_rng(5)
    outputs, truths = [], []
    interval = 1.0 / 30.0

    def camera_pose(t: float) -> tuple[FloatArray, FloatArray]:
        rotation, position = body_pose(t, position0, velocity_world, rotation0, rate_body)
        return camera_pose_in_world(
            rotation, position, camera.rotation_body_camera, camera.translation_body_camera
        )

    for k in range(frames):
        t = k * interval
        mid_rotation, mid_position = body_pose(
            t - 0.5 * interval, position0, velocity_world, rotation0, rate_body
        )
        height = camera_height_above_ground(mid_position[2], mid_rotation, camera)
        assert height == pytest.approx(camera_pose(t - 0.5 * interval)[1][2])
        image = (
            render_ground(camera, *camera_pose(t))
            if renderer is None
            else renderer.render([camera_pose(s) for s in renderer.config.exposure_times(t)], t)
        )
        gyro = rate_body + rng.normal(0.0, gyro_noise_std, 3)
        outputs.append(estimator.process(t, image, gyro, height))
        truths.append(mid_rotation.T @ velocity_world)
    return outputs, truths


def test_estimator_recovers_body_velocity_while_rotating() -> None:
    camera = crazyflie_fx798t()
    velocity, rate = np.array([0.3, -0.2, 0.15]), np.array([0.2, -0.15, 0.5])
    outputs, truths = fly(camera, velocity, rate, frames=8)
    assert isinstance(outputs[0], NoEstimate) and "first frame" in outputs[0].reason
    errors = []
    for output, truth in zip(outputs[1:], truths[1:], strict=True):
        assert isinstance(output, FlowVelocity), output
        assert output.velocity is not None
        assert output.n_inliers >= 0.8 * output.n_features >= 30
        errors.append(output.velocity - truth)
        sigma = np.sqrt(np.diag(output.covariance))
        assert np.all(sigma > 0) and np.all(sigma < 0.02)
    rms = np.sqrt(np.mean(np.square(errors), axis=0))
    assert np.all(rms < [0.004, 0.004, 0.008]), rms


def test_reported_covariance_matches_the_error_on_simulator_frames() -> None:
    """The simulator's frames (motion blur, sensor noise), both cameras, 0.3 m/s while turning
    at 0.5, 1 and 1.5 m over three patches of ground, the gyro with the noise the
    configuration assumes: per axis, the mean of (e/σ)² lies inside the χ² bounds of an
    honest covariance (a σ 2× too small gives about 4, 2× too large about 0.25).

    Successive errors are correlated (lag-1 mostly −0.2 to +0.5 measured; their squares then
    up to +0.25), which widens the spread of a mean square by up to (1 + ρ²)/(1 − ρ²) ≈ 1.7: the
    bounds use N/1.7 degrees of freedom, two-sided at 0.1%.
    """
    config = FlowConfig()
    world = World(WorldConfig(ground=GroundConfig(seed=3)))
    flights = (((-2.0, -2.0, 0.5), 0.3), ((2.0, -2.0, 1.0), 2.0), ((2.0, 2.0, 1.5), 3.6))
    normalised = []
    for camera in (vrep_512(), crazyflie_fx798t()):
        renderer = Renderer(camera, world, RenderConfig(exposure_s=0.01, blur_samples=2), seed=3)
        for start, heading in flights:
            outputs, truths = fly(
                camera,
                0.3 * np.array([np.cos(heading), np.sin(heading), 0.0]),
                np.array([0.04, -0.03, 0.35]),
                frames=41,
                config=config,
                start=start,
                attitude=(0.03, -0.02, heading),
                renderer=renderer,
                gyro_noise_std=config.gyro_noise_std_radps,
            )
            for output, truth in zip(outputs[1:], truths[1:], strict=True):
                assert isinstance(output, FlowVelocity) and output.velocity is not None
                sigma = np.sqrt(np.diag(output.covariance))
                normalised.append((output.velocity - truth) / sigma)
    dof = len(normalised) / 1.7
    low, high = stats.chi2.ppf([0.0005, 0.9995], dof) / dof
    mean_square = np.mean(np.square(normalised), axis=0)
    assert np.all((low < mean_square) & (mean_square < high)), (mean_square, low, high)


def test_lever_arm_and_mounting_are_taken_into_account() -> None:
    """A camera yawed 90° on the body and 10 cm off its center, body spinning at 1 rad/s."""
    mount = euler_to_matrix(0.0, 0.0, np.pi / 2) @ crazyflie_fx798t().rotation_body_camera
    camera = crazyflie_fx798t().with_mount(mount, [0.1, 0.05, -0.02])
    velocity, rate = np.array([0.1, 0.2, 0.0]), np.array([0.0, 0.1, 1.0])
    outputs, truths = fly(camera, velocity, rate, frames=5)
    errors = []
    for output, truth in zip(outputs[1:], truths[1:], strict=True):
        assert isinstance(output, FlowVelocity) and output.velocity is not None
        errors.append(output.velocity - truth)
    # Without the lever arm the error would be |ω × t_BC| ≈ 0.1 m/s.
    assert np.max(np.abs(errors)) < 0.01


def test_without_height_only_velocity_over_height() -> None:
    camera = crazyflie_fx798t()
    estimator = FlowEstimator(camera)
    rotation_wc, position_wc = camera_pose_in_world(
        np.eye(3), [0.0, 0.0, 0.5], camera.rotation_body_camera, camera.translation_body_camera
    )
    estimator.process(0.0, render_ground(camera, rotation_wc, position_wc), np.zeros(3))
    moved = render_ground(camera, rotation_wc, position_wc + np.array([0.01, 0.0, 0.0]))
    output = estimator.process(1.0 / 30.0, moved, np.zeros(3), None)
    assert isinstance(output, FlowVelocity) and output.velocity is None
    np.testing.assert_allclose(output.velocity_over_height, [0.6, 0.0, 0.0], atol=0.01)
    assert output.t == pytest.approx(1.0 / 60.0)


def test_lowpass_follows_the_first_order_recurrence() -> None:
    camera = crazyflie_fx798t()
    velocity, rate = np.array([0.2, 0.1, -0.1]), np.array([0.3, 0.0, 0.2])
    raw, _ = fly(camera, velocity, rate, frames=5)
    filtered, _ = fly(camera, velocity, rate, frames=5, config=FlowConfig(lowpass_cutoff_hz=5.0))
    gain = 1.0 - np.exp(-2.0 * np.pi * 5.0 / 30.0)
    assert isinstance(raw[1], FlowVelocity) and isinstance(filtered[1], FlowVelocity)
    state = raw[1].velocity
    np.testing.assert_allclose(filtered[1].velocity, state)
    for raw_k, filtered_k in zip(raw[2:], filtered[2:], strict=True):
        assert isinstance(raw_k, FlowVelocity) and isinstance(filtered_k, FlowVelocity)
        state = state + gain * (raw_k.velocity - state)
        np.testing.assert_allclose(filtered_k.velocity, state, atol=1e-12)


@pytest.mark.parametrize(
    ("spoil", "reason"),
    [
        (lambda image: (image // 12).astype(np.uint8), "too dark"),
        (lambda image: np.full_like(image, 128), "too uniform"),
        (lambda image: cv2.GaussianBlur(image, (0, 0), 12.0), "too blurred"),
    ],
)
def test_unusable_frames_give_no_estimate(
    spoil: Callable[[np.ndarray], np.ndarray], reason: str
) -> None:
    camera = crazyflie_fx798t()
    rotation_wc, position_wc = camera_pose_in_world(
        np.eye(3), [0.0, 0.0, 1.0], camera.rotation_body_camera, camera.translation_body_camera
    )
    image = render_ground(camera, rotation_wc, position_wc)
    estimator = FlowEstimator(camera)
    estimator.process(0.0, image, np.zeros(3), 1.0)
    output = estimator.process(1 / 30, spoil(image), np.zeros(3), 1.0)
    assert isinstance(output, NoEstimate)
    assert reason in output.reason
    # The next good frame restarts the tracking, the one after gives an estimate again.
    assert isinstance(estimator.process(2 / 30, image, np.zeros(3), 1.0), NoEstimate)
    output = estimator.process(3 / 30, image, np.zeros(3), 1.0)
    assert isinstance(output, FlowVelocity) and output.velocity is not None
    np.testing.assert_allclose(output.velocity, 0.0, atol=2e-3)


def test_a_gap_in_time_restarts_the_tracking() -> None:
    camera = crazyflie_fx798t()
    rotation_wc, position_wc = camera_pose_in_world(
        np.eye(3), [0.0, 0.0, 1.0], camera.rotation_body_camera, camera.translation_body_camera
    )
    image = render_ground(camera, rotation_wc, position_wc)
    estimator = FlowEstimator(camera)
    estimator.process(0.0, image, np.zeros(3), 1.0)
    for t in (0.0, 2.0):  # repeated time, then a two-second gap
        output = estimator.process(t, image, np.zeros(3), 1.0)
        assert isinstance(output, NoEstimate) and "restarted" in output.reason


def test_bad_images_raise_a_clear_error() -> None:
    estimator = FlowEstimator(crazyflie_fx798t())
    with pytest.raises(InputDataError, match="does not match camera"):
        estimator.process(0.0, np.zeros((100, 100), np.uint8), np.zeros(3))
    with pytest.raises(InputDataError, match="8-bit"):
        estimator.process(0.0, np.zeros((480, 720), np.float32), np.zeros(3))


def test_non_finite_gyro_gives_no_estimate() -> None:
    camera = crazyflie_fx798t()
    rotation_wc, position_wc = camera_pose_in_world(
        np.eye(3), [0.0, 0.0, 1.0], camera.rotation_body_camera, camera.translation_body_camera
    )
    image = render_ground(camera, rotation_wc, position_wc)
    estimator = FlowEstimator(camera)
    estimator.process(0.0, image, np.zeros(3), 1.0)
    output = estimator.process(1 / 30, image, [np.nan, 0.0, 0.0], 1.0)
    assert isinstance(output, NoEstimate) and "gyro" in output.reason


def test_config_rejects_min_above_max() -> None:
    with pytest.raises(ValueError, match="min_features"):
        FlowConfig(min_features=90, max_features=80)


def test_lens_jacobian_matches_finite_differences() -> None:
    camera = crazyflie_fx798t()
    points = np.random.default_rng(14).uniform(-0.7, 0.7, (50, 2))
    step = 1e-6
    for axis in range(2):
        offset = np.zeros(2)
        offset[axis] = step
        numeric = (
            camera.normalized_to_pixels(camera.distort_normalized(points + offset))
            - camera.normalized_to_pixels(camera.distort_normalized(points - offset))
        ) / (2 * step)
        np.testing.assert_allclose(lens_jacobian(camera, points)[:, :, axis], numeric, atol=1e-5)


@pytest.mark.parametrize("contiguous", [True, False])
def test_patch_mosaic_stacks_the_image_squares_about_the_centres(contiguous: bool) -> None:
    rng = np.random.default_rng(21)
    radius, side = 4, 9
    image = rng.integers(0, 256, (40, 60), dtype=np.uint8)
    padded = cv2.copyMakeBorder(image, radius, radius, radius, radius, cv2.BORDER_REPLICATE)
    if not contiguous:  # the same pixels, one column in two of a wider array
        wide = np.zeros((padded.shape[0], 2 * padded.shape[1]), np.uint8)
        wide[:, ::2] = padded
        padded = wide[:, ::2]
    # Corners and edges of the image, and random pixels inside.
    centres = np.vstack([[[0, 0], [59, 39], [0, 39], [59, 0]], rng.integers(0, (60, 40), (6, 2))])
    mosaic = patch_mosaic(padded, centres, radius)
    assert mosaic.shape == (len(centres) * side, side)
    for k, (column, row) in enumerate(centres):
        # The square of the padded image whose centre is pixel (column, row) of the image.
        expected = padded[row : row + side, column : column + side]
        np.testing.assert_array_equal(mosaic[k * side : (k + 1) * side], expected)
    np.testing.assert_array_equal(mosaic[radius::side, radius], image[centres[:, 1], centres[:, 0]])


def test_features_stay_spread_while_the_view_zooms_out() -> None:
    """A rising camera: the tracked features converge on the image center; the periodic
    top-up keeps every cell of the grid supplied."""
    camera = vrep_512()
    texture = ground_texture()
    center = 0.5 * (TEXTURE_SIDE - 1)
    tracker = FeatureTracker(camera)
    for k in range(25):
        scale = 0.97**k  # image pixels per texel
        image_from_texture = np.array(
            [
                [scale, 0.0, 255.5 - scale * center],
                [0.0, scale, 255.5 - scale * center],
                [0.0, 0.0, 1.0],
            ]
        )
        image = cv2.warpPerspective(texture, image_from_texture, (512, 512), flags=cv2.INTER_AREA)
        tracks = tracker.track(image)
    pixels = camera.normalized_to_pixels(tracks.current)
    cells = (pixels[:, 1] // 171).astype(int) * 4 + (pixels[:, 0] // 128).astype(int)
    assert np.all(np.bincount(cells, minlength=12) >= 2)


def test_tracker_matches_whole_image_pyramidal_lucas_kanade() -> None:
    """The patch mosaics give the solution of OpenCV's Lucas–Kanade on the whole images."""
    camera = vrep_512()
    image = tracker_frame()
    homography = np.array([[1.01, 0.012, 5.7], [-0.008, 0.995, -4.3], [1.5e-5, -1e-5, 1.0]])
    warped = cv2.warpPerspective(image, homography, (512, 512), flags=cv2.INTER_LINEAR)
    tracker = FeatureTracker(camera)
    tracker.track(image)
    tracks = tracker.track(warped)
    start = camera.normalized_to_pixels(tracks.previous).astype(np.float32)
    whole, status, _ = cv2.calcOpticalFlowPyrLK(
        image,
        warped,
        start,
        None,
        winSize=(15, 15),
        maxLevel=2,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01),
    )
    assert len(start) >= 60 and np.all(status == 1)
    difference = np.linalg.norm(camera.normalized_to_pixels(tracks.current) - whole, axis=1)
    assert np.max(difference) < 0.02


def test_tracker_drops_features_whose_patch_changes() -> None:
    """An occluder pasted over part of the second frame: the features under it are not kept."""
    camera = vrep_512()
    image = tracker_frame()
    shifted = np.roll(image, (2, 3), axis=(0, 1))
    occluded = shifted.copy()
    occluded[160:320, 160:320] = cv2.resize(
        ground_texture()[1024:, 1024:], (160, 160), interpolation=cv2.INTER_AREA
    )
    tracker = FeatureTracker(camera)
    tracker.track(image)
    held = camera.normalized_to_pixels(tracker.track(image).current)
    tracks = tracker.track(occluded)
    previous = camera.normalized_to_pixels(tracks.previous)
    under = np.all((held >= 168) & (held < 312), axis=1)
    assert np.count_nonzero(under) >= 5
    assert not np.any(np.all((previous >= 168) & (previous < 312), axis=1))
    motion = camera.normalized_to_pixels(tracks.current) - previous
    np.testing.assert_allclose(motion, np.broadcast_to([3.0, 2.0], motion.shape), atol=0.05)


def test_tracker_keeps_every_feature_of_a_noise_free_shift() -> None:
    """Patch errors of an exact shift are rounding (≈ 0.01): the ratio to their near-zero
    median must not drop them (``patch_error_floor``)."""
    camera = vrep_512()
    image = tracker_frame()
    tracker = FeatureTracker(camera)
    tracker.track(image)
    held = len(tracker.track(image).ids)
    tracks = tracker.track(np.roll(image, (2, 3), axis=(0, 1)))
    inside = np.all(camera.normalized_to_pixels(tracks.previous) < 500, axis=1)
    assert held >= 20 and np.count_nonzero(inside) >= held - 3
