"""Environment geometry: obstacle distances, normals, poses, tissue laws and bad inputs.

References are written here and share no code with the library: closed-form distances to a
plane, a ball, a torus (a vessel bent on a circle), a cone (a tapering vessel) and a cylinder,
and a brute-force maximum over a dense sampling of a spline built in the test.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.interpolate import CubicSpline
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from models import (
    Environment,
    Obstacle,
    ParameterError,
    Plane,
    Proximity,
    Sphere,
    Tissue,
    Vessel,
)

#: Central-difference step for the normals [m]: the distance is smooth on a scale of
#: millimetres here, so the truncation error (h^2 / 6 * d''' ~ 1e-14 / 1e-6 m^-2 ~ 1e-8) and
#: the rounding error (1e-16 * 0.05 m / 1e-7 m ~ 1e-10) are both far below the tolerance.
STEP = 1e-7
#: Tolerance on a finite-difference normal [-].
NORMAL_TOLERANCE = 1e-6


def finite_difference_gradient(obstacle: Obstacle, points: np.ndarray) -> np.ndarray:
    gradient = np.empty_like(points)
    for axis in range(3):
        step = np.zeros(3)
        step[axis] = STEP
        ahead = obstacle.query(points + step).distance
        behind = obstacle.query(points - step).distance
        gradient[:, axis] = (ahead - behind) / (2.0 * STEP)
    return gradient


def check_proximity(obstacle: Obstacle, points: np.ndarray) -> Proximity:
    """Shapes, unit normals, the closest point on the surface and normal = FD gradient."""
    proximity = obstacle.query(points)
    n = points.shape[0]
    assert proximity.distance.shape == (n,)
    assert proximity.normal.shape == (n, 3)
    assert proximity.closest.shape == (n, 3)
    np.testing.assert_allclose(np.linalg.norm(proximity.normal, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(
        proximity.closest,
        points - proximity.distance[:, None] * proximity.normal,
        atol=1e-12,
    )
    np.testing.assert_allclose(obstacle.query(proximity.closest).distance, 0.0, atol=1e-12)
    gradient = finite_difference_gradient(obstacle, points)
    np.testing.assert_allclose(proximity.normal, gradient, atol=NORMAL_TOLERANCE)
    return proximity


# ----------------------------------------------------------------------------------- plane


def test_plane_distance_is_the_signed_height_over_the_wall() -> None:
    rng = np.random.default_rng(1)
    normal = np.array([1.0, -2.0, 0.5])
    point = np.array([0.01, 0.02, -0.03])
    plane = Plane(point, normal * 7.0, friction_coefficient=0.3)  # normalized on input
    points = rng.uniform(-0.05, 0.05, (50, 3))
    unit = normal / math.sqrt(1.0 + 4.0 + 0.25)
    expected = np.array([sum(u * (p - a) for u, p, a in zip(unit, q, point)) for q in points])
    proximity = check_proximity(plane, points)
    np.testing.assert_allclose(proximity.distance, expected, atol=1e-15)
    np.testing.assert_allclose(proximity.normal, np.tile(unit, (50, 1)), atol=1e-15)
    assert plane.friction_coefficient == 0.3
    assert plane.tissue is None and plane.rigid


# ---------------------------------------------------------------------------------- sphere


def fibonacci_sphere(count: int) -> np.ndarray:
    """Nearly uniform unit vectors (golden-angle spiral)."""
    k = np.arange(count) + 0.5
    z = 1.0 - 2.0 * k / count
    phi = math.pi * (3.0 - math.sqrt(5.0)) * k
    r = np.sqrt(1.0 - z * z)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def nearest_on_sphere(point: np.ndarray, center: np.ndarray, radius: float) -> float:
    """Distance from a point to a sphere: best of a spiral sampling, refined by Nelder-Mead."""
    surface = center + radius * fibonacci_sphere(20_000)
    start = surface[np.argmin(np.linalg.norm(surface - point, axis=1))] - center

    def gap(angles: np.ndarray) -> float:
        polar, azimuth = angles
        on = center + radius * np.array(
            [
                math.sin(polar) * math.cos(azimuth),
                math.sin(polar) * math.sin(azimuth),
                math.cos(polar),
            ]
        )
        return float(np.linalg.norm(point - on))

    guess = [math.acos(np.clip(start[2] / radius, -1, 1)), math.atan2(start[1], start[0])]
    result = minimize(gap, guess, method="Nelder-Mead", options={"xatol": 1e-12, "fatol": 1e-15})
    return float(result.fun)


@pytest.mark.parametrize("inside", [False, True])
def test_sphere_distance_against_a_search_over_its_surface(inside: bool) -> None:
    rng = np.random.default_rng(2)
    center, radius = np.array([0.01, -0.02, 0.04]), 0.025
    sphere = Sphere(center, radius, inside=inside)
    points = center + rng.uniform(-0.05, 0.05, (40, 3))
    nearest = np.array([nearest_on_sphere(point, center, radius) for point in points])
    inner = np.linalg.norm(points - center, axis=1) < radius
    sign = np.where(inner == inside, 1.0, -1.0)  # free space is inside for inside=True
    proximity = check_proximity(sphere, points)
    # Nelder-Mead to 1e-12 rad on the angles: the nearest distance to ~1e-13 m (it is
    # stationary there); 1e-11 m leaves room for a point near a pole of the angles.
    np.testing.assert_allclose(proximity.distance, sign * nearest, atol=1e-11)


def test_sphere_center_gives_a_finite_unit_normal() -> None:
    for inside in (False, True):
        proximity = Sphere([0.0, 0.0, 0.0], 0.01, inside=inside).query([[0.0, 0.0, 0.0]])
        assert np.all(np.isfinite(proximity.normal))
        assert np.linalg.norm(proximity.normal[0]) == pytest.approx(1.0)
        assert proximity.distance[0] == pytest.approx(0.01 if inside else -0.01)
        assert np.linalg.norm(proximity.closest[0]) == pytest.approx(0.01)


# ---------------------------------------------------------------------------------- vessel


def arc_centerline(count: int, bend: float = 0.03, angle: float = math.pi) -> np.ndarray:
    theta = np.linspace(0.0, angle, count)
    return np.column_stack([bend * np.cos(theta), bend * np.sin(theta), np.zeros(count)])


def test_vessel_on_a_circle_is_a_torus() -> None:
    # Exact reference: the distance from a point to a circle of radius B in the plane z = 0
    # is sqrt((sqrt(x^2 + y^2) - B)^2 + z^2). The spline through 81 points of the half
    # circle (spacing h = 1.2 mm) deviates from it by ~(h^4 / B^3) / 384 ~ 2e-10 m.
    bend, radius = 0.03, 0.008
    vessel = Vessel(arc_centerline(81, bend), radius)
    rng = np.random.default_rng(3)
    theta = rng.uniform(0.3, math.pi - 0.3, 60)  # away from the open ends
    rho = rng.uniform(0.1, 0.95, 60) * radius
    phi = rng.uniform(0.0, 2.0 * math.pi, 60)
    planar = bend + rho * np.cos(phi)
    points = np.column_stack([planar * np.cos(theta), planar * np.sin(theta), rho * np.sin(phi)])
    to_circle = np.sqrt((np.hypot(points[:, 0], points[:, 1]) - bend) ** 2 + points[:, 2] ** 2)
    proximity = check_proximity(vessel, points)
    np.testing.assert_allclose(proximity.distance, radius - to_circle, atol=1e-9)
    # The length of the smooth centreline is the half circle's, pi * B, to the same accuracy.
    assert vessel.length == pytest.approx(math.pi * bend, abs=1e-8)


def test_vessel_navigation_queries_follow_the_arc() -> None:
    bend = 0.03
    vessel = Vessel(arc_centerline(41, bend), [0.008 + 0.0001 * k for k in range(41)])
    s = np.array([0.0, 0.25, 0.5, 1.0]) * vessel.length
    theta = s / bend
    points = vessel.point_at(s)
    np.testing.assert_allclose(points[:, 0], bend * np.cos(theta), atol=1e-8)
    np.testing.assert_allclose(points[:, 1], bend * np.sin(theta), atol=1e-8)
    circle_tangents = np.column_stack([-np.sin(theta), np.cos(theta), 0 * theta])
    tangents = vessel.tangent_at(s)
    # Inside, the spline's tangent is fourth-order accurate; at the ends the not-a-knot
    # condition makes it third order, (h / B)^3 / 6 ~ 1e-4 rad for h / B = pi / 40.
    np.testing.assert_allclose(tangents[1:3], circle_tangents[1:3], atol=1e-6)
    np.testing.assert_allclose(tangents, circle_tangents, atol=1e-4)
    radii = vessel.radius_at(s)
    assert radii[0] == pytest.approx(0.008) and radii[-1] == pytest.approx(0.012)
    assert vessel.point_at(0.5 * vessel.length).shape == (3,)


def test_tapering_vessel_is_a_cone() -> None:
    # A straight vessel whose radius grows linearly, r(x) = r0 + m x: the wall, the envelope
    # of the balls of radius r(x), is a cone touching each ball at the half-angle
    # alpha = asin(m) from the axis. In a meridian plane the wall is the line
    # rho = (r0 + m x) / cos(alpha), and the distance from (x, rho) to that line is
    # ((r0 + m x) / cos(alpha) - rho) / sqrt(1 + tan(alpha)^2).
    r0, slope = 0.004, 0.08
    x = np.linspace(0.0, 0.1, 11)
    vessel = Vessel(np.column_stack([x, 0 * x, 0 * x]), r0 + slope * x)
    rng = np.random.default_rng(4)
    along = rng.uniform(0.025, 0.075, 50)  # interior intervals (the radius is flat at the ends)
    rho = rng.uniform(0.1, 0.9, 50) * (r0 + slope * along)
    phi = rng.uniform(0.0, 2.0 * math.pi, 50)
    points = np.column_stack([along, rho * np.cos(phi), rho * np.sin(phi)])
    alpha = math.asin(slope)
    wall = (r0 + slope * along) / math.cos(alpha)
    expected = (wall - rho) / math.sqrt(1.0 + math.tan(alpha) ** 2)
    proximity = check_proximity(vessel, points)
    np.testing.assert_allclose(proximity.distance, expected, atol=1e-12)


def test_vessel_against_a_dense_sampling_of_its_spline() -> None:
    # A wiggly centreline: the test builds its own chord-length cubic spline through the
    # points (the documented curve) and takes the best of 100,000 samples of r - |p - c|.
    t = np.linspace(0.0, 1.0, 9)
    nodes = np.column_stack([0.1 * t, 0.01 * np.sin(5.0 * t), 0.008 * np.cos(3.0 * t)])
    radius = 0.004
    vessel = Vessel(nodes, radius)
    knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(nodes, axis=0), axis=1))])
    samples = CubicSpline(knots, nodes, axis=0)(np.linspace(0.0, knots[-1], 100_000))
    rng = np.random.default_rng(5)
    base = CubicSpline(knots, nodes, axis=0)(rng.uniform(0.1, 0.9, 40) * knots[-1])
    points = base + rng.normal(size=(40, 3)) * 0.0015
    nearest = np.sqrt(((points[:, None, :] - samples[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
    proximity = check_proximity(vessel, points)
    # Sample spacing 1.2 um: the sampled minimum is off by at most (0.6 um)^2 / (2 * 0.1 mm).
    np.testing.assert_allclose(proximity.distance, radius - nearest, atol=2e-9)


def test_vessel_goes_on_straight_beyond_its_open_ends() -> None:
    # Two points: a straight cylinder. Points before the start and after the end are measured
    # against the same infinite cylinder, distance = r - (distance to the axis).
    radius = 0.005
    vessel = Vessel([[0.0, 0.0, 0.0], [0.0, 0.0, 0.05]], radius)
    rng = np.random.default_rng(6)
    z = np.concatenate([rng.uniform(-0.03, -0.001, 20), rng.uniform(0.051, 0.08, 20)])
    lateral = rng.uniform(-0.006, 0.006, (40, 2))
    points = np.column_stack([lateral, z])
    proximity = check_proximity(vessel, points)
    np.testing.assert_allclose(proximity.distance, radius - np.hypot(*lateral.T), atol=1e-15)


def test_vessel_with_varying_radius_has_continuous_exact_normals_across_its_ends() -> None:
    rng = np.random.default_rng(7)
    nodes = arc_centerline(7, 0.04, 0.5 * math.pi)
    vessel = Vessel(nodes, [0.006, 0.008, 0.007, 0.009, 0.006, 0.0065, 0.007])
    # Around both end planes (the start at (0.04, 0, 0), tangent +y; the end at (0, 0.04, 0),
    # tangent -x), and along the body.
    starts = np.array([0.04, 0.0, 0.0]) + rng.uniform(-0.004, 0.004, (30, 3))
    ends = np.array([0.0, 0.04, 0.0]) + rng.uniform(-0.004, 0.004, (30, 3))
    theta = rng.uniform(0.0, 0.5 * math.pi, 30)
    body = np.column_stack([0.04 * np.cos(theta), 0.04 * np.sin(theta), 0 * theta])
    body += rng.uniform(-0.004, 0.004, (30, 3))
    check_proximity(vessel, np.concatenate([starts, ends, body]))


def test_vessel_point_on_its_centreline_gets_a_finite_normal() -> None:
    vessel = Vessel([[0.0, 0.0, 0.0], [0.0, 0.0, 0.05]], 0.005)
    proximity = vessel.query([[0.0, 0.0, 0.02]])
    assert proximity.distance[0] == pytest.approx(0.005)
    assert np.linalg.norm(proximity.normal[0]) == pytest.approx(1.0)
    assert abs(proximity.normal[0, 2]) < 1e-12  # perpendicular to the centreline


# ------------------------------------------------------------------------------------ pose


def obstacles_for_pose() -> list[Obstacle]:
    return [
        Plane([0.01, 0.0, 0.03], [-1.0, 0.2, 0.0]),
        Sphere([0.0, 0.01, 0.04], 0.02, inside=True),
        Sphere([0.0, 0.01, 0.04], 0.02),
        Vessel(arc_centerline(9), np.linspace(0.008, 0.01, 9)),
    ]


@pytest.mark.parametrize("index", range(4))
def test_moved_obstacle_at_moved_points_measures_the_same(index: int) -> None:
    rng = np.random.default_rng(10 + index)
    obstacle = obstacles_for_pose()[index]
    points = rng.uniform(-0.03, 0.03, (30, 3)) + [0.0, 0.01, 0.01]
    before = obstacle.query(points)
    rotation = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    offset = rng.normal(size=3) * 0.01
    reference = obstacle.reference_point
    obstacle.move(offset=offset, rotation=rotation)
    moved = (points - reference) @ rotation.T + reference + offset
    after = obstacle.query(moved)
    name = type(obstacle).__name__
    np.testing.assert_allclose(after.distance, before.distance, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(after.normal, before.normal @ rotation.T, atol=1e-9, err_msg=name)
    expected_closest = (before.closest - reference) @ rotation.T + reference + offset
    np.testing.assert_allclose(after.closest, expected_closest, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(obstacle.position, offset, atol=1e-15)
    np.testing.assert_allclose(obstacle.rotation, rotation, atol=1e-12)
    check_proximity(obstacle, moved)
    # set_pose is absolute: back to the initial geometry.
    obstacle.set_pose([0.0, 0.0, 0.0])
    np.testing.assert_allclose(obstacle.query(points).distance, before.distance, atol=1e-12)


def test_moves_compose_like_one_pose() -> None:
    rng = np.random.default_rng(20)
    first, second = (Rotation.from_rotvec(rng.normal(size=3)).as_matrix() for _ in range(2))
    a, b = rng.normal(size=3) * 0.01, rng.normal(size=3) * 0.01
    stepwise, direct = obstacles_for_pose()[3], obstacles_for_pose()[3]
    stepwise.move(offset=a, rotation=first)
    stepwise.move(offset=b, rotation=second)
    direct.set_pose(a + b, second @ first)
    points = rng.uniform(-0.03, 0.03, (30, 3))
    np.testing.assert_allclose(
        stepwise.query(points).distance, direct.query(points).distance, atol=1e-12
    )
    # A translation-only move keeps the shape: a plane moved along its normal by 1 mm is
    # 1 mm closer to every point on the free side.
    plane = Plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    plane.move(offset=[0.0, 0.0, 0.001])
    assert plane.query([[0.0, 0.0, 0.01]]).distance[0] == pytest.approx(0.009)


def test_vessel_navigation_queries_follow_its_pose() -> None:
    vessel = Vessel(arc_centerline(9), 0.008)
    rotation = Rotation.from_rotvec([0.0, 0.0, 0.5 * math.pi]).as_matrix()
    start = vessel.point_at(0.0)
    middle = vessel.point_at(0.5 * vessel.length)
    vessel.move(offset=[0.0, 0.0, 0.01], rotation=rotation)
    np.testing.assert_allclose(vessel.point_at(0.0), start + [0.0, 0.0, 0.01], atol=1e-15)
    expected = rotation @ (middle - start) + start + [0.0, 0.0, 0.01]
    np.testing.assert_allclose(vessel.point_at(0.5 * vessel.length), expected, atol=1e-12)


# ---------------------------------------------------------------------------------- tissue

TISSUES = [Tissue.linear(300.0), Tissue.exponential(stiffness=200.0, growth=800.0)]


@pytest.mark.parametrize("tissue", TISSUES, ids=["linear", "exponential"])
def test_tissue_force_stiffness_energy_agree(tissue: Tissue) -> None:
    delta = np.linspace(1e-4, 5e-3, 40)
    h = 1e-8  # [m]; the laws vary on the scale 1/b = 1.25 mm, rounding ~1e-16 * f / h
    np.testing.assert_allclose(
        tissue.stiffness(delta),
        (tissue.force(delta + h) - tissue.force(delta - h)) / (2 * h),
        rtol=1e-6,
    )
    np.testing.assert_allclose(
        tissue.force(delta),
        (tissue.energy(delta + h) - tissue.energy(delta - h)) / (2 * h),
        rtol=1e-6,
    )
    # The energy is the integral of the force, by adaptive quadrature of the law written here.
    k, b = tissue.initial_stiffness, tissue.growth

    def law(x: float) -> float:
        return k * x if b == 0.0 else k / b * math.expm1(b * x)

    integrals = [quad(law, 0.0, float(d), epsabs=0.0, epsrel=1e-12)[0] for d in delta]
    np.testing.assert_allclose(tissue.energy(delta), integrals, rtol=1e-10)
    assert tissue.stiffness(0.0) == 0.0 and tissue.force(-1e-3) == 0.0
    np.testing.assert_array_equal(tissue.energy([-1e-3, 0.0]), 0.0)
    # At first touch the stiffness is k; the force starts at 0 with slope k.
    assert tissue.stiffness(1e-12) == pytest.approx(k)


def test_tissue_laws_against_their_formulas() -> None:
    assert Tissue.linear(300.0).force(0.002) == pytest.approx(0.6)
    exponential = Tissue.exponential(200.0, 800.0)
    assert exponential.force(0.002) == pytest.approx(200.0 / 800.0 * (math.exp(1.6) - 1.0))
    assert exponential.stiffness(0.002) == pytest.approx(200.0 * math.exp(1.6))
    # Weak growth tends to the linear law, energies included (small b * delta: the series).
    weak = Tissue.exponential(300.0, 1e-6)
    np.testing.assert_allclose(weak.energy([1e-5, 1e-3]), 150.0 * np.array([1e-10, 1e-6]), 1e-8)
    assert weak.force(1e-3) == pytest.approx(0.3, rel=1e-8)


def test_tissue_laws_reach_the_obstacles() -> None:
    tissue = Tissue.linear(250.0)
    assert not Plane([0, 0, 0], [0, 0, 1], tissue=tissue).rigid
    assert Sphere([0, 0, 0], 0.01, tissue=tissue).tissue is tissue


# ----------------------------------------------------------------------------- environment


def test_environment_queries_every_obstacle_in_order() -> None:
    obstacles = obstacles_for_pose()
    env = Environment(obstacles)
    points = np.random.default_rng(30).uniform(-0.02, 0.02, (10, 3))
    answers = env.query(points)
    assert len(answers) == len(env) == 4 and env.obstacles == obstacles
    for obstacle, answer in zip(obstacles, answers, strict=True):
        np.testing.assert_array_equal(answer.distance, obstacle.query(points).distance)
    env.obstacles[0].move(offset=[0.001, 0.0, 0.0])  # the environment holds the obstacle itself
    assert obstacles[0].position[0] == 0.001


def test_check_clear_names_the_obstacle_and_the_arc_length() -> None:
    wall = Plane([0.0, 0.0, 0.05], [0.0, 0.0, -1.0])  # free space below z = 0.05
    soft = Plane([0.0, 0.0, 0.01], [0.0, 0.0, -1.0], tissue=Tissue.linear(100.0))
    atrium = Sphere([0.0, 0.0, 0.0], 0.04, inside=True)
    env = Environment([wall, soft, atrium])
    s = np.linspace(0.0, 0.05, 11)
    straight = np.column_stack([0 * s, 0 * s, s])  # along z from the base
    with pytest.raises(ParameterError) as failure:
        env.check_clear(straight[:9], radius=0.0015, where=s[:9])  # to z = 0.04
    message = str(failure.value)
    assert "obstacles[2] (Sphere)" in message
    assert "point 8" in message and "arc length 0.04 m" in message
    assert "0.0015" in message
    # The wall: the tip at z = 0.049 is 1 mm from it, less than the 1.5 mm radius.
    env_wall = Environment([soft, wall])
    points = straight.copy()
    points[-1, 2] = 0.049
    with pytest.raises(ParameterError, match=r"obstacles\[1\] \(Plane\).*point 10.*0\.05 m"):
        env_wall.check_clear(points, radius=0.0015, where=s)
    # Clear of the rigid wall (the compliant one is crossed, which is allowed), also resting
    # on it exactly one radius away; without `where`, points are named by index only.
    env_wall.check_clear(points[:-1], radius=0.0015)
    resting = np.array([[0.0, 0.0, 0.05 - 0.0015]])
    env_wall.check_clear(resting, radius=0.0015)
    with pytest.raises(ParameterError, match="point 0, position"):
        env_wall.check_clear(resting, radius=0.0016)


# --------------------------------------------------------------------------- vectorization


def python_calls(obstacle: Obstacle, points: np.ndarray) -> int:
    """Number of Python-level function calls that one query makes."""
    calls = 0

    def profile(frame: object, event: str, arg: object) -> None:
        nonlocal calls
        if event == "call":
            calls += 1

    sys.setprofile(profile)
    try:
        obstacle.query(points)
    finally:
        sys.setprofile(None)
    return calls


@pytest.mark.parametrize("index", range(4))
def test_queries_do_not_loop_over_points(index: int) -> None:
    # A loop over points would make the Python call count grow with N; a vectorized query
    # makes the same calls for 2 or 200 points (the Newton iterations of the vessel may
    # differ by a few, each a fixed number of calls).
    obstacle = obstacles_for_pose()[index]
    rng = np.random.default_rng(40)
    few = python_calls(obstacle, rng.uniform(-0.02, 0.02, (2, 3)))
    many = python_calls(obstacle, rng.uniform(-0.02, 0.02, (200, 3)))
    assert many < few + 100, (type(obstacle).__name__, few, many)


# ------------------------------------------------------------------------------ bad inputs


def make_vessel(**change: object) -> Vessel:
    arguments: dict = {"centerline": arc_centerline(5), "radius": 0.01} | change
    return Vessel(**arguments)


BAD_INPUTS = {
    "plane NaN normal": (lambda: Plane([0, 0, 0], [np.nan, 0, 1]), "normal"),
    "plane zero normal": (lambda: Plane([0, 0, 0], [0, 0, 0]), "normal: expected a nonzero"),
    "plane point of 2": (lambda: Plane([0, 0], [0, 0, 1]), r"point: expected shape \(3\)"),
    "plane string normal": (lambda: Plane([0, 0, 0], "up"), "normal"),
    "negative friction": (
        lambda: Plane([0, 0, 0], [0, 0, 1], friction_coefficient=-0.1),
        "friction_coefficient: must be >= 0",
    ),
    "NaN friction": (
        lambda: Sphere([0, 0, 0], 0.01, friction_coefficient=float("nan")),
        "friction_coefficient",
    ),
    "tissue not a Tissue": (lambda: Plane([0, 0, 0], [0, 0, 1], tissue=300.0), "tissue"),
    "sphere zero radius": (lambda: Sphere([0, 0, 0], 0.0), "radius: must be > 0"),
    "sphere negative radius": (lambda: Sphere([0, 0, 0], -0.01), "radius: must be > 0"),
    "sphere NaN center": (lambda: Sphere([0, np.nan, 0], 0.01), "center"),
    "sphere inside not a bool": (lambda: Sphere([0, 0, 0], 0.01, inside="yes"), "inside"),
    "vessel one point": (
        lambda: make_vessel(centerline=[[0, 0, 0]]),
        "centerline: expected at least 2 points",
    ),
    "vessel repeated point": (
        lambda: make_vessel(centerline=[[0, 0, 0], [0, 0, 0.01], [0, 0, 0.01], [0, 0, 0.02]]),
        "centerline: points 1 and 2 are the same",
    ),
    "vessel flat centreline": (
        lambda: make_vessel(centerline=[0.0, 0.01, 0.02]),
        r"centerline: expected shape \(N, 3\)",
    ),
    "vessel doubling back": (
        lambda: make_vessel(centerline=[[0, 0, 0], [0, 0, 0.01], [0, 0, 0]]),
        "centerline: the smooth curve",
    ),
    "vessel zero radius": (lambda: make_vessel(radius=0.0), "radius: entries must be"),
    "vessel negative radius entry": (
        lambda: make_vessel(radius=[0.01, 0.01, -0.01, 0.01, 0.01]),
        r"radius: entries must be finite numbers > 0, got -0.01 at point 2",
    ),
    "vessel radius of wrong length": (
        lambda: make_vessel(radius=[0.01, 0.01]),
        r"radius: expected a scalar or one value per centerline point, shape \(5,\)",
    ),
    "vessel NaN radius": (lambda: make_vessel(radius=float("nan")), "radius"),
    "vessel taper too steep": (
        lambda: make_vessel(
            centerline=[[0, 0, 0], [0, 0, 0.01], [0, 0, 0.02]], radius=[0.001, 0.02, 0.02]
        ),
        r"radius: changes faster than the centreline advances",
    ),
    "linear zero stiffness": (lambda: Tissue.linear(0.0), "stiffness: must be > 0"),
    "linear negative stiffness": (lambda: Tissue.linear(-1.0), "stiffness: must be > 0"),
    "exponential zero growth": (lambda: Tissue.exponential(100.0, 0.0), "growth: must be > 0"),
    "exponential negative growth": (lambda: Tissue.exponential(100.0, -5.0), "growth"),
    "exponential NaN stiffness": (lambda: Tissue.exponential(float("nan"), 5.0), "stiffness"),
    "NaN penetration": (lambda: Tissue.linear(1.0).force([0.0, np.nan]), "penetration"),
    "query NaN point": (
        lambda: Sphere([0, 0, 0], 0.01).query([[0, 0, 0], [0, np.inf, 0]]),
        "points: entries must be finite",
    ),
    "query NaN float array": (
        lambda: make_vessel().query(np.array([[0.0, np.nan, 0.0]])),
        r"points: entries must be finite, got \[0.0, nan, 0.0\] at row 0",
    ),
    "query one point flat": (
        lambda: Plane([0, 0, 0], [0, 0, 1]).query(np.zeros(3)),
        r"points: expected shape \(N, 3\)",
    ),
    "rotation scaled": (
        lambda: Plane([0, 0, 0], [0, 0, 1]).move(rotation=2.0 * np.eye(3)),
        "rotation: expected a rotation matrix",
    ),
    "rotation reflection": (
        lambda: Sphere([0, 0, 0], 0.01).set_pose([0, 0, 0], np.diag([1.0, 1.0, -1.0])),
        r"det R = -1",
    ),
    "rotation shape": (lambda: make_vessel().move(rotation=np.eye(2)), "rotation"),
    "offset NaN": (lambda: make_vessel().move(offset=[0, np.nan, 0]), "offset"),
    "navigation beyond the end": (
        lambda: make_vessel().point_at(1.0),
        r"arc_length: expected values in \[0, ",
    ),
    "navigation negative": (lambda: make_vessel().radius_at([-0.01]), "arc_length"),
    "environment of a non-obstacle": (
        lambda: Environment([Plane([0, 0, 0], [0, 0, 1]), 3]),
        r"obstacles\[1\]",
    ),
    "environment of one obstacle": (
        lambda: Environment(Plane([0, 0, 0], [0, 0, 1])),  # type: ignore[arg-type]
        "obstacles: expected a sequence",
    ),
    "check_clear zero radius": (
        lambda: Environment([]).check_clear([[0, 0, 0]], radius=0.0),
        "radius: must be > 0",
    ),
    "check_clear where of wrong length": (
        lambda: Environment([]).check_clear([[0, 0, 0]], radius=0.001, where=[0.0, 1.0]),
        r"where: expected shape \(1\)",
    ),
}


@pytest.mark.parametrize("case", BAD_INPUTS, ids=list(BAD_INPUTS))
def test_bad_inputs_raise_a_parameter_error_naming_the_field(case: str) -> None:
    build, message = BAD_INPUTS[case]
    with pytest.raises(ParameterError, match=message):
        build()


def test_good_inputs_in_every_form_pass() -> None:
    Plane((0, 0, 0), np.array([0, 0, 2]))
    Sphere(np.zeros(3), 1, inside=np.bool_(True))
    Vessel([[0, 0, 0], [0, 0, 1]], np.array([0.1, 0.2]))
    Tissue.exponential(np.float32(5.0), 3)
    Plane([0, 0, 0], [0, 0, 1]).query([(0, 0, 1)])
    # A rotation written to 8 digits passes, projected exactly onto SO(3).
    written = np.round(Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix(), 8)
    sphere = Sphere([0, 0, 0], 1.0)
    sphere.move(rotation=written)
    np.testing.assert_allclose(sphere.rotation.T @ sphere.rotation, np.eye(3), atol=1e-15)
