"""Continuous homography solver against closed-form flow of known (v, ω, n, d)."""

import numpy as np
import pytest

from quadland.geometry import FloatArray
from quadland.vision.homography import (
    HomographyEstimate,
    NoEstimate,
    decompose,
    derotated_flow,
    design_matrix,
    ransac_continuous_homography,
    solve_continuous_homography,
)


def plane_flow(
    points: FloatArray,
    velocity: FloatArray,
    angular_velocity: FloatArray,
    normal: FloatArray,
    distance: float,
) -> FloatArray:
    """Exact image flow (normalised/s) of plane points nᵀX = d seen by a camera moving at (v, ω).

    (v, ω) are the camera's own velocities in {C}; a static point moves as
    Ẋ = −ω × X − v, and ṗ = (Ẋ − p Ż) / Z.
    """
    normal = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    rays = np.column_stack([points, np.ones(len(points))])
    depth = distance / (rays @ normal)
    assert np.all(depth > 0)
    world = rays * depth[:, None]
    moving = -np.cross(angular_velocity, world) - velocity
    return (moving[:, :2] - points * moving[:, 2:3]) / depth[:, None]


def random_points(rng: np.random.Generator, count: int, half_width: float = 0.8) -> FloatArray:
    return rng.uniform(-half_width, half_width, (count, 2))


CASES = [
    # v (m/s, camera frame), ω (rad/s), n, d (m)
    ((0.2, -0.133, -0.167), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 1.0),
    ((0.3, 0.1, 0.05), (0.4, -0.3, 0.8), (0.1, -0.2, 1.0), 0.7),
    ((0.0, 0.0, 0.5), (0.2, 0.1, -0.3), (0.0, 0.0, 1.0), 1.5),
    ((-0.05, 0.4, -0.3), (-0.6, 0.2, 0.1), (-0.3, 0.25, 1.0), 2.0),
]


@pytest.mark.parametrize(("velocity", "angular_velocity", "normal", "distance"), CASES)
def test_exact_flow_gives_exact_velocity_and_normal(
    velocity: tuple[float, float, float],
    angular_velocity: tuple[float, float, float],
    normal: tuple[float, float, float],
    distance: float,
) -> None:
    rng = np.random.default_rng(3)
    points = random_points(rng, 30)
    v, w = np.array(velocity), np.array(angular_velocity)
    flow = plane_flow(points, v, w, np.array(normal), distance)
    estimate = solve_continuous_homography(points, flow, w)
    assert isinstance(estimate, HomographyEstimate)
    np.testing.assert_allclose(estimate.velocity_over_distance, v / distance, atol=1e-10)
    np.testing.assert_allclose(
        estimate.normal, np.array(normal) / np.linalg.norm(normal), atol=1e-8
    )
    expected_homography = np.outer(-v, estimate.normal) / distance
    np.testing.assert_allclose(estimate.homography, expected_homography, atol=1e-10)
    assert estimate.residual_rms < 1e-10


def test_weights_keep_exact_flow_exact_and_scale_the_covariance() -> None:
    rng = np.random.default_rng(15)
    points = random_points(rng, 30)
    v, w = np.array([0.1, 0.2, -0.3]), np.array([0.3, 0.0, -0.2])
    flow = plane_flow(points, v, w, np.array([0.0, 0.1, 1.0]), 0.9)
    weights = rng.uniform(0.5, 2.0, (30, 1, 1)) * np.eye(2) + rng.uniform(-0.2, 0.2, (30, 2, 2))
    estimate = solve_continuous_homography(points, flow, w, residual_weights=weights)
    assert isinstance(estimate, HomographyEstimate)
    np.testing.assert_allclose(estimate.velocity_over_distance, v / 0.9, atol=1e-10)
    # Uniform weights of 400 (pixels per normalised unit) with a floor of 1 (px/s) give the
    # same covariance as no weights with a floor of 1/400.
    floored = solve_continuous_homography(
        points,
        flow,
        w,
        residual_weights=400.0 * np.tile(np.eye(2), (30, 1, 1)),
        flow_sigma_floor=1.0,
    )
    plain = solve_continuous_homography(points, flow, w, flow_sigma_floor=1.0 / 400.0)
    assert isinstance(floored, HomographyEstimate) and isinstance(plain, HomographyEstimate)
    np.testing.assert_allclose(floored.covariance, plain.covariance, rtol=1e-9)


def test_four_points_are_enough() -> None:
    points = np.array([[-0.5, -0.4], [0.6, -0.3], [0.4, 0.5], [-0.3, 0.45]])
    v, w = np.array([0.1, -0.2, 0.3]), np.array([0.05, 0.1, -0.2])
    estimate = solve_continuous_homography(points, plane_flow(points, v, w, [0, 0, 1], 1.2), w)
    assert isinstance(estimate, HomographyEstimate)
    np.testing.assert_allclose(estimate.velocity_over_distance, v / 1.2, atol=1e-10)


def test_lambda_normalisation_fixes_the_vertical_velocity_a_pseudo_inverse_gets_wrong() -> None:
    """The issue's case: v/d = (0.2, −0.133, −0.167) over level ground.

    The pseudo-inverse of the full 9-unknown system returns the trace-free
    member H̄ − (tr H̄ / 3) I of the family; read as if it were H̄ it loses a
    third of the velocity along the normal, which is what the original
    implementation reported (v_z ≈ −0.109 instead of −0.167).
    """
    rng = np.random.default_rng(4)
    points = random_points(rng, 60)
    v = np.array([0.2, -0.133, -0.167])
    flow = plane_flow(points, v, np.zeros(3), np.array([0.0, 0.0, 1.0]), 1.0)
    # The original approach: all nine entries, pseudo-inverse, no λ step.
    # The h₃₃ column: −x in a point's x row, −y in its y row.
    full_design = np.column_stack([design_matrix(points), -points.reshape(-1)])
    naive = (np.linalg.pinv(full_design) @ flow.reshape(-1)).reshape(3, 3)
    _, _, rows_v = np.linalg.svd(naive)
    naive_normal = rows_v[0] * np.sign(rows_v[0, 2])
    naive_velocity = -(naive @ naive_normal)
    assert abs(naive_velocity[2] - (-0.111)) < 0.01  # biased by a third along the normal
    estimate = solve_continuous_homography(points, flow, np.zeros(3))
    assert isinstance(estimate, HomographyEstimate)
    np.testing.assert_allclose(estimate.velocity_over_distance, v, atol=1e-10)


def test_gauge_does_not_matter() -> None:
    """Any H̄ + λI decomposes to the same velocity: λ comes from the middle eigenvalue."""
    v, n = np.array([0.3, -0.1, 0.2]), np.array([0.0, 0.6, 0.8])
    homography = np.outer(-v, n) / 1.3
    points = np.array([[0.1, 0.2]])
    for shift in (-2.0, 0.0, 0.37, 5.0):
        derotated, velocity, normal, _ = decompose(homography + shift * np.eye(3), points)
        np.testing.assert_allclose(derotated, homography, atol=1e-12)
        np.testing.assert_allclose(velocity, v / 1.3, atol=1e-12)
        np.testing.assert_allclose(normal, n, atol=1e-12)


def test_derotation_removes_pure_rotation() -> None:
    rng = np.random.default_rng(5)
    points = random_points(rng, 20)
    w = np.array([0.3, -0.7, 0.4])
    flow = plane_flow(points, np.zeros(3), w, np.array([0.0, 0.0, 1.0]), 1.0)
    np.testing.assert_allclose(derotated_flow(points, flow, w), 0.0, atol=1e-12)
    estimate = solve_continuous_homography(points, flow, w)
    assert isinstance(estimate, HomographyEstimate)
    np.testing.assert_allclose(estimate.velocity_over_distance, 0.0, atol=1e-12)


def test_zero_flow_is_a_zero_velocity_not_nan() -> None:
    """A hovering camera: zero flow is a valid, finite, zero velocity (never NaN)."""
    points = random_points(np.random.default_rng(6), 25)
    estimate = solve_continuous_homography(points, np.zeros_like(points), np.zeros(3))
    assert isinstance(estimate, HomographyEstimate)
    assert np.all(np.isfinite(estimate.velocity_over_distance))
    np.testing.assert_allclose(estimate.velocity_over_distance, 0.0, atol=1e-15)
    assert np.all(np.isfinite(estimate.covariance))


def test_covariance_matches_the_scatter_of_noisy_estimates() -> None:
    rng = np.random.default_rng(7)
    points = random_points(rng, 60)
    v, w = np.array([0.25, -0.1, -0.15]), np.array([0.2, 0.3, -0.4])
    flow = plane_flow(points, v, w, np.array([0.05, 0.1, 1.0]), 1.0)
    sigma = 2e-3
    estimates, covariances = [], []
    for _ in range(400):
        estimate = solve_continuous_homography(points, flow + rng.normal(0, sigma, flow.shape), w)
        assert isinstance(estimate, HomographyEstimate)
        estimates.append(estimate.velocity_over_distance)
        covariances.append(estimate.covariance)
    scatter = np.std(np.array(estimates) - v, axis=0)
    predicted = np.sqrt(np.diag(np.mean(covariances, axis=0)))
    np.testing.assert_allclose(predicted, scatter, rtol=0.15)
    assert np.all(np.abs(np.mean(estimates, axis=0) - v) < 3 * scatter / np.sqrt(400) + 1e-4)


def test_gyro_error_is_in_the_covariance() -> None:
    """Exact flow, noisy gyro: the scatter is all from the gyro, and the covariance says so."""
    rng = np.random.default_rng(17)
    points = random_points(rng, 60)
    v, w = np.array([0.2, 0.1, -0.2]), np.array([0.3, -0.2, 0.1])
    flow = plane_flow(points, v, w, np.array([0.0, 0.1, 1.0]), 1.0)
    sigma = 2e-3
    estimates, covariances = [], []
    for _ in range(400):
        estimate = solve_continuous_homography(
            points, flow, w + rng.normal(0, sigma, 3), angular_velocity_sigma=sigma
        )
        assert isinstance(estimate, HomographyEstimate)
        estimates.append(estimate.velocity_over_distance)
        covariances.append(estimate.covariance)
    scatter = np.std(np.array(estimates) - v, axis=0)
    predicted = np.sqrt(np.diag(np.mean(covariances, axis=0)))
    np.testing.assert_allclose(predicted, scatter, rtol=0.15)
    assert np.all(scatter > 1e-4)  # the gyro error does move the estimate


def test_noise_floor_bounds_the_covariance_from_below() -> None:
    points = random_points(np.random.default_rng(8), 12)
    exact = solve_continuous_homography(points, np.zeros_like(points), np.zeros(3))
    floored = solve_continuous_homography(
        points, np.zeros_like(points), np.zeros(3), flow_sigma_floor=1e-3
    )
    assert isinstance(exact, HomographyEstimate) and isinstance(floored, HomographyEstimate)
    assert np.all(np.diag(exact.covariance) < 1e-20)
    assert np.all(np.diag(floored.covariance) > 1e-9)


@pytest.mark.parametrize(
    ("points", "reason"),
    [
        (np.array([[0.1, 0.2], [0.3, -0.1], [-0.2, 0.4]]), "too few points"),
        (
            np.column_stack([np.linspace(-0.5, 0.5, 10), 0.3 * np.linspace(-0.5, 0.5, 10)]),
            "degenerate",
        ),
        (np.tile([[0.2, -0.1]], (8, 1)), "degenerate"),
        (np.empty((0, 2)), "too few points"),
    ],
)
def test_degenerate_points_give_no_estimate(points: FloatArray, reason: str) -> None:
    flow = 0.1 * np.ones_like(points)
    for estimate in (
        solve_continuous_homography(points, flow, np.zeros(3)),
        ransac_continuous_homography(
            points, flow, np.zeros(3), threshold=0.01, rng=np.random.default_rng(0), min_inliers=4
        ),
    ):
        assert isinstance(estimate, NoEstimate)
        assert reason in estimate.reason


def test_non_finite_input_gives_no_estimate() -> None:
    points = random_points(np.random.default_rng(9), 10)
    flow = np.zeros_like(points)
    flow[3, 0] = np.nan
    estimate = solve_continuous_homography(points, flow, np.zeros(3))
    assert isinstance(estimate, NoEstimate) and "non-finite" in estimate.reason
    estimate = solve_continuous_homography(points, np.zeros_like(points), [np.inf, 0, 0])
    assert isinstance(estimate, NoEstimate)


def test_ransac_keeps_the_dominant_plane_against_30_percent_on_a_second_plane() -> None:
    """70% of the points on the ground 1 m away, 30% on a box top 0.3 m higher."""
    rng = np.random.default_rng(10)
    v, w = np.array([0.3, -0.2, 0.1]), np.array([0.1, -0.2, 0.3])
    ground, box = random_points(rng, 56), rng.uniform(0.1, 0.6, (24, 2))
    ground_flow = plane_flow(ground, v, w, np.array([0.0, 0.0, 1.0]), 1.0)
    box_flow = plane_flow(box, v, w, np.array([0.0, 0.0, 1.0]), 0.7)
    points = np.vstack([ground, box])
    sigma = 1e-3
    flow = np.vstack([ground_flow, box_flow]) + rng.normal(0, sigma, (80, 2))
    robust = ransac_continuous_homography(
        points, flow, w, threshold=4 * sigma, rng=np.random.default_rng(11)
    )
    assert isinstance(robust, HomographyEstimate)
    assert np.count_nonzero(robust.inliers[:56]) >= 54
    assert np.count_nonzero(robust.inliers[56:]) == 0
    assert np.linalg.norm(robust.velocity_over_distance - v) < 3e-3
    plain = solve_continuous_homography(points, flow, w)
    assert isinstance(plain, HomographyEstimate)
    assert np.linalg.norm(plain.velocity_over_distance - v) > 10 * np.linalg.norm(
        robust.velocity_over_distance - v
    )


def test_ransac_is_reproducible_with_the_same_seed() -> None:
    rng = np.random.default_rng(12)
    points = random_points(rng, 40)
    flow = plane_flow(points, np.array([0.1, 0.0, 0.0]), np.zeros(3), np.array([0, 0, 1.0]), 1.0)
    flow[:10] += rng.normal(0, 0.05, (10, 2))
    first, second = (
        ransac_continuous_homography(
            points, flow, np.zeros(3), threshold=1e-3, rng=np.random.default_rng(seed)
        )
        for seed in (1, 1)
    )
    assert isinstance(first, HomographyEstimate) and isinstance(second, HomographyEstimate)
    np.testing.assert_array_equal(first.velocity_over_distance, second.velocity_over_distance)
    np.testing.assert_array_equal(first.inliers, second.inliers)


def test_ransac_without_consensus_gives_no_estimate() -> None:
    rng = np.random.default_rng(13)
    points = random_points(rng, 40)
    flow = rng.normal(0, 0.1, (40, 2))
    estimate = ransac_continuous_homography(
        points, flow, np.zeros(3), threshold=1e-3, rng=rng, min_inliers=10
    )
    assert isinstance(estimate, NoEstimate)
    assert "too few inliers" in estimate.reason
    assert estimate.n_points == 40


def test_prior_inliers_hypothesis_finds_the_plane_that_sampling_missed() -> None:
    """One random sample only (usually contaminated): the previous frame's plane still wins."""
    rng = np.random.default_rng(16)
    v, w = np.array([0.3, 0.1, -0.1]), np.array([0.0, 0.2, 0.1])
    ground, box = random_points(rng, 44), rng.uniform(-0.7, 0.0, (36, 2))
    points = np.vstack([ground, box])
    flow = np.vstack(
        [
            plane_flow(ground, v, w, np.array([0.0, 0.0, 1.0]), 1.0),
            plane_flow(box, v, w, np.array([0.0, 0.0, 1.0]), 0.6),
        ]
    ) + rng.normal(0, 1e-3, (80, 2))
    prior = np.zeros(80, dtype=bool)
    prior[:30] = True  # part of the ground, as tracked from the previous frame
    for seed in range(5):
        estimate = ransac_continuous_homography(
            points,
            flow,
            w,
            threshold=4e-3,
            rng=np.random.default_rng(seed),
            iterations=1,
            prior_inliers=prior,
        )
        assert isinstance(estimate, HomographyEstimate)
        assert np.count_nonzero(estimate.inliers[:44]) >= 42
        assert np.count_nonzero(estimate.inliers[44:]) == 0
        assert np.linalg.norm(estimate.velocity_over_distance - v) < 3e-3
