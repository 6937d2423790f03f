"""Test data for tip contacts of any direction: the tip's cap pushed into walls.

Made like :mod:`tests.scenarios` (the independent Cosserat rod read through the same simulated
sensors), on Back et al.'s four-tendon catheter, whose soft tip bends by up to 80 deg.
"""

from __future__ import annotations

import numpy as np

from models import PointLoad, presets
from tests import scenarios

#: Friction coefficient of the walls of :func:`back_cap_frames` [-].
WALL_FRICTION = 0.5


def random_cap_direction(rng: np.random.Generator, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """A wall normal the cap can face and a force direction in its friction cone (tip frame).

    The normal is uniform over the hemisphere that faces the tip (n . t <= 0,
    from head-on to grazing); the force's tangential part is uniform over the cone's disk
    (at most ``mu`` times its normal part). Both unit vectors, in the tip's frame (z along
    the tangent).
    """
    cos_theta = rng.uniform(0.0, 1.0)
    phi = rng.uniform(0.0, 2.0 * np.pi)
    sin_theta = np.sqrt(1.0 - cos_theta**2)
    normal = np.array([sin_theta * np.cos(phi), sin_theta * np.sin(phi), -cos_theta])
    e1 = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    beta = rng.uniform(0.0, 2.0 * np.pi)
    slip = mu * np.sqrt(rng.uniform(0.0, 1.0))  # uniform over the disk of radius mu
    direction = normal + slip * (np.cos(beta) * e1 + np.sin(beta) * e2)
    return normal, direction / np.linalg.norm(direction)


def back_cap_frames(
    n_frames: int, rng: np.random.Generator, **sensors
) -> tuple[list[scenarios.Frame], list[np.ndarray], list[np.ndarray]]:
    """The tip of Back et al.'s catheter pushed into walls of random orientation, 10-30 mN.

    Each frame has its own wall (:func:`random_cap_direction`, friction ``WALL_FRICTION``,
    fixed in the loaded tip frame by a follower load, see :func:`tests.scenarios.tip_force`)
    and its own tensions on two neighbouring tendons, so the tip bends by 0-80 deg in
    turning directions: the axial part of the force may dominate.

    Returns:
        The frames, the walls' normals (base frame, pointing toward the catheter) and the
        walls' points (the loaded tip's position) [m].
    """
    catheter = scenarios.frictionless(presets.back2016())
    solver = scenarios.fine_solver(catheter)
    frames, normals, points = [], [], []
    while len(frames) < n_frames:
        i = len(frames)
        phase = 2 * np.pi * i / n_frames
        tensions = [0.3 + 0.2 * np.cos(phase), 0.0, 0.2 + 0.15 * np.sin(phase), 0.0]
        normal, direction = random_cap_direction(rng, WALL_FRICTION)
        magnitude = rng.uniform(0.01, 0.03)
        try:
            force = scenarios.tip_force(solver, tensions, direction, magnitude)
        except RuntimeError:
            continue  # no follower equilibrium for this wall: draw another
        loaded = solver.solve(tensions, [PointLoad(catheter.length, force)])
        rotation = loaded.rotations([catheter.length])[0]
        frames.append(
            scenarios.simulate(catheter, tensions, [(catheter.length, force)], rng, **sensors)
        )
        normals.append(rotation @ normal)
        points.append(loaded.tip_position.copy())
    return frames, normals, points


def wall_press_frames(
    n_frames: int,
    rng: np.random.Generator,
    friction_coefficient: float,
    tilt: float,
    **sensors,
) -> tuple[list[scenarios.Frame], list[np.ndarray]]:
    """Yaftian's tip pressed into a still wall with friction, the tip sliding on it.

    The force regulation's case (:func:`observer.control.setups.force_regulation`): tension
    0.6-1.2 N on the first tendon bends the catheter; the wall's normal is ``tilt`` [rad] from
    head-on (``-t``, ``t`` the unloaded tip's tangent), turned about the bending plane's normal;
    the normal force is 0.05-0.3 N and the friction force is at the cone's edge
    (``friction_coefficient`` times the normal force), against the tip's sliding: along the
    tangent's projection on the wall, backwards (a press by insertion pushes the tip along
    it). Head-on (no projection) the tip slides in a random direction on the wall. The force
    is fixed in the base frame (the wall does not turn with the tip).

    Returns:
        The frames and the walls' normals (base frame, toward the catheter).
    """
    catheter = presets.yaftian()
    solver = scenarios.fine_solver(catheter)
    frames, normals = [], []
    for i in range(n_frames):
        tensions = [0.6 + 0.6 * (0.5 - 0.5 * np.cos(2 * np.pi * i / n_frames)), 0.0]
        unloaded = solver.solve(tensions)
        tangent = unloaded.rotations([catheter.length])[0][:, 2]
        axis = np.cross(tangent, unloaded.tip_position)  # normal of the bending plane
        axis = axis / np.linalg.norm(axis) if np.linalg.norm(axis) > 1e-9 else np.eye(3)[1]
        across = np.cross(axis, tangent)
        normal = -np.cos(tilt) * tangent + np.sin(tilt) * across
        along = tangent - (tangent @ normal) * normal
        if np.linalg.norm(along) < 1e-6:
            angle = rng.uniform(0.0, 2.0 * np.pi)
            along = np.cos(angle) * axis + np.sin(angle) * across
        slide = along / np.linalg.norm(along)
        magnitude = rng.uniform(0.05, 0.3)  # [N] normal force
        force = magnitude * (normal - friction_coefficient * slide)
        frames.append(
            scenarios.simulate(catheter, tensions, [(catheter.length, force)], rng, **sensors)
        )
        normals.append(normal)
    return frames, normals
