"""Test data for the contact observer, made by a model the observer does not use.

Shapes come from the independent Cosserat-rod shooting of :mod:`tests.references` (a
continuous rod, not a PRB chain), read through simulated sensors with realistic noise:
positions 0.1 mm per coordinate at 32 points, FBG curvature 0.05 1/m at 32 gratings, tip pose
0.1 mm / 0.5 deg, tensions 1 % relative. The rod has no tendon friction, so scenarios use
catheters with frictionless channels.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from models import Catheter, PointLoad, Section, StaticsSolver, Tendon, presets
from observer import ShapeMeasurement
from tests.references import cosserat_rod

POSITION_STD = 1e-4  # [m] per coordinate
CURVATURE_STD = 0.05  # [1/m]
TIP_POSITION_STD = 1e-4  # [m]
TIP_ROTATION_STD = np.deg2rad(0.5)  # [rad]
TENSION_RELATIVE_STD = 0.01  # [-]


@dataclass
class Frame:
    """One simulated frame: what the sensors read and what was true."""

    tensions: np.ndarray  # measured [N]
    shape: ShapeMeasurement
    true_tensions: np.ndarray  # [N]
    contacts: list[tuple[float, np.ndarray]]  # true (arc length [m], force [N])
    tangents: list[np.ndarray]  # true backbone tangent at each contact


def frictionless(catheter: Catheter) -> Catheter:
    """The same catheter with friction-free channels (the reference rod has no friction)."""
    return replace(
        catheter,
        tendons=tuple(replace(t, friction_coefficient=0.0) for t in catheter.tendons),
    )


def long_catheter() -> Catheter:
    """A 120 mm two-section, two-tendon catheter for the multi-contact scenarios."""
    return Catheter(
        name="long_120mm",
        length=0.12,
        outer_diameter=2.33e-3,
        sections=[Section(0.07, 2.0e-3, 2.0e-3 / 1.4), Section(0.05, 5.0e-4, 5.0e-4 / 1.4)],
        tendons=[Tendon(0.8e-3, 0.0), Tendon(0.8e-3, np.pi)],
    )


def simulate(
    catheter: Catheter,
    tensions: np.ndarray,
    contacts: list[tuple[float, np.ndarray]],
    rng: np.random.Generator,
    *,
    positions: bool = True,
    curvatures: bool = False,
    tip_pose: bool = False,
    noise: bool = True,
) -> Frame:
    """Solve the reference rod and read it through the sensors."""
    length = catheter.length
    s_pos = np.linspace(length / 32, length, 32)
    s_fbg = np.linspace(length / 64, length - length / 64, 32)
    s_eval = np.unique(np.concatenate([s_pos, s_fbg, [c[0] for c in contacts], [length]]))
    rod = cosserat_rod(
        length,
        [(s.length, s.bending_stiffness, s.torsional_stiffness) for s in catheter.sections],
        tendons=[(t.offset, t.angle, t.anchor, T) for t, T in zip(catheter.tendons, tensions)],
        loads=[(s, np.asarray(f, dtype=float), np.zeros(3)) for s, f in contacts],
        eval_arc_lengths=s_eval,
    )
    index = {float(s): i for i, s in enumerate(rod["s"])}
    scale = 1.0 if noise else 0.0
    kwargs = {}
    if positions:
        p = rod["positions"][[index[float(s)] for s in s_pos]]
        p = p + rng.normal(scale=scale * POSITION_STD, size=p.shape)
        kwargs.update(arc_lengths=s_pos, positions=p, position_std=POSITION_STD)
    if curvatures:
        u = rod["curvatures"][[index[float(s)] for s in s_fbg], :2]
        u = u + rng.normal(scale=scale * CURVATURE_STD, size=u.shape)
        kwargs.update(curvature_arc_lengths=s_fbg, curvatures=u, curvature_std=CURVATURE_STD)
    if tip_pose:
        tip = rod["tip_position"] + rng.normal(scale=scale * TIP_POSITION_STD, size=3)
        turn = Rotation.from_rotvec(rng.normal(scale=scale * TIP_ROTATION_STD, size=3))
        kwargs.update(
            tip_position=tip,
            tip_position_std=TIP_POSITION_STD,
            tip_rotation=turn.as_matrix() @ rod["tip_rotation"],
            tip_rotation_std=TIP_ROTATION_STD,
        )
    tensions = np.asarray(tensions, dtype=float)
    measured = np.maximum(
        tensions * (1 + rng.normal(scale=scale * TENSION_RELATIVE_STD, size=tensions.shape)), 0.0
    )
    tangents = [rod["rotations"][index[float(s)]][:, 2] for s, _ in contacts]
    return Frame(measured, ShapeMeasurement(**kwargs), tensions, list(contacts), tangents)


def lateral(force: np.ndarray, tangent: np.ndarray) -> np.ndarray:
    """Component of a force perpendicular to the backbone tangent."""
    return force - (force @ tangent) * tangent


def fine_solver(catheter: Catheter) -> StaticsSolver:
    """A 64-link PRB statics solver (finer chains are slow to allocate in Pinocchio)."""
    return StaticsSolver(catheter.discretize(64))


def tip_force(
    solver: StaticsSolver,
    tensions: list[float],
    direction_in_tip: np.ndarray,
    magnitude: float,
    arc_length: float | None = None,
) -> np.ndarray:
    """The base-frame tip force that is ``direction_in_tip`` in the *loaded* tip frame.

    With ``arc_length`` [m], the same for a force at that point of the body, in its frame.

    Forces fixed relative to the unloaded shape would not do: a soft tip turns by a radian
    under load, and a force that entered through the wall before loading can end up mostly
    axial, outside every friction cone. The fixed point (a follower load) is found on the PRB
    chain of ``solver`` (:func:`fine_solver`); the data are then made by the rod, whose tip
    turns by at most about 1e-4 rad more, so the force stays inside the cone.
    """
    s = solver.chain.catheter.length if arc_length is None else arc_length
    return follower_forces(solver, tensions, [(s, direction_in_tip, magnitude)])[0][1]


def follower_forces(
    solver: StaticsSolver, tensions: list[float], loads: list[tuple[float, np.ndarray, float]]
) -> list[tuple[float, np.ndarray]]:
    """Base-frame forces of several points, each fixed in its point's *loaded* frame.

    ``loads`` holds (arc length [m], direction in the point's frame, magnitude [N]); the
    fixed point of all of them together is found as in :func:`tip_force`.
    """
    s = np.array([load[0] for load in loads], dtype=float)
    directions = [m * np.asarray(d, dtype=float) / np.linalg.norm(d) for _, d, m in loads]
    rotations = solver.solve(tensions).rotations(s)
    for _ in range(60):
        forces = [rotations[i] @ directions[i] for i in range(len(s))]
        loaded = solver.solve(tensions, [PointLoad(x, f) for x, f in zip(s, forces, strict=True)])
        change = float(np.max(np.abs(loaded.rotations(s) - rotations), initial=0.0))
        rotations = loaded.rotations(s)
        if change < 1e-10:
            return [(float(x), rotations[i] @ directions[i]) for i, x in enumerate(s)]
    raise RuntimeError("follower_forces: no follower-load equilibrium found; lower the forces")


def prb_stream(
    catheter: Catheter,
    tensions: list,
    contacts: list,
    rng: np.random.Generator,
    *,
    positions: bool = True,
    curvatures: bool = False,
    tip_pose: bool = False,
) -> list[tuple[np.ndarray, ShapeMeasurement]]:
    """(measured tensions, shape) frames of a stream made by a 64-link PRB chain, with noise.

    For long smooth streams (speed, streaming behaviour), where the rod would be too slow.
    ``contacts`` holds one list of (arc length [m], force [N]) per frame.
    """
    solver = fine_solver(catheter)
    length = catheter.length
    s_pos = np.linspace(length / 32, length, 32)
    s_fbg = np.linspace(length / 64, length - length / 64, 32)
    frames = []
    for tension, loads in zip(tensions, contacts, strict=True):
        eq = solver.solve(tension, [PointLoad(s, f) for s, f in loads])
        kwargs = {}
        if positions:
            p = eq.positions(s_pos) + rng.normal(scale=POSITION_STD, size=(32, 3))
            kwargs.update(arc_lengths=s_pos, positions=p, position_std=POSITION_STD)
        if curvatures:
            u = eq.curvatures(s_fbg)[:, :2] + rng.normal(scale=CURVATURE_STD, size=(32, 2))
            kwargs.update(curvature_arc_lengths=s_fbg, curvatures=u, curvature_std=CURVATURE_STD)
        if tip_pose:
            turn = Rotation.from_rotvec(rng.normal(scale=TIP_ROTATION_STD, size=3))
            kwargs.update(
                tip_position=eq.tip_position + rng.normal(scale=TIP_POSITION_STD, size=3),
                tip_position_std=TIP_POSITION_STD,
                tip_rotation=turn.as_matrix() @ eq.tip_rotation,
                tip_rotation_std=TIP_ROTATION_STD,
            )
        noise = 1 + rng.normal(scale=TENSION_RELATIVE_STD, size=len(tension))
        frames.append((np.maximum(np.asarray(tension) * noise, 0.0), ShapeMeasurement(**kwargs)))
    return frames


def multi_contact_stream(
    n_frames: int, rng: np.random.Generator
) -> list[tuple[np.ndarray, ShapeMeasurement]]:
    """The three contacts of :data:`MULTI_CONTACTS` growing slowly, 1 ms apart, FBG + positions.

    Forces grow by 50 % per second and the tension swings at 1 Hz, from a 64-link PRB
    (:func:`prb_stream`): the smooth stream of the streaming tests and benchmark.
    """
    t = np.arange(n_frames) * 1e-3  # [s]
    contacts = [[(s, (1 + 0.5 * x) * f) for s, f in MULTI_CONTACTS] for x in t]
    tensions = [[0.5 + 0.2 * np.sin(2 * np.pi * x), 0.0] for x in t]
    return prb_stream(long_catheter(), tensions, contacts, rng, curvatures=True)


def yaftian_tip_frames(
    n_frames: int, rng: np.random.Generator, axial: float | np.ndarray = -0.14, **sensors
) -> list[Frame]:
    """Planar tip contact on Yaftian's catheter: 0.02-0.5 N, tension 0.2-1.2 N.

    In the loaded tip frame, the force pushes against the bend with a slight push back along
    the tangent (by default, axial part -0.14 of the lateral, inside a friction cone of 0.3;
    ``axial`` may also give one ratio per frame).
    """
    ratios = np.broadcast_to(np.asarray(axial, dtype=float), (n_frames,))
    catheter = presets.yaftian()
    solver = fine_solver(catheter)
    frames = []
    for i in range(n_frames):
        phase = i / max(n_frames - 1, 1)
        magnitude = 0.02 + 0.48 * phase
        tensions = [0.2 + 1.0 * (0.5 - 0.5 * np.cos(2 * np.pi * phase)), 0.0]
        force = tip_force(solver, tensions, np.array([-1.0, 0.0, ratios[i]]), magnitude)
        frames.append(simulate(catheter, tensions, [(catheter.length, force)], rng, **sensors))
    return frames


def back_tip_frames(n_frames: int, rng: np.random.Generator, **sensors) -> list[Frame]:
    """3D tip contact on Back et al.'s four-tendon catheter, 10-30 mN, direction turning.

    The force enters through the catheter wall: in the loaded tip frame its lateral direction
    turns, and its axial part is -10 % of the lateral (inside a friction cone of 0.3). The
    magnitudes are what this soft tip (EI = 6.4e-5 N*m^2) takes: 30 mN already turns it by
    80 deg, and above about 50 mN a follower load at the tip has no unique equilibrium.
    """
    catheter = frictionless(presets.back2016())
    solver = fine_solver(catheter)
    frames = []
    for i in range(n_frames):
        phase = 2 * np.pi * i / n_frames
        tensions = [0.3 + 0.2 * np.cos(phase), 0.0, 0.2 + 0.15 * np.sin(phase), 0.0]
        magnitude = 0.01 * (2 + np.sin(0.5 * phase))
        direction = np.array([np.cos(0.7 * phase), np.sin(0.7 * phase), -0.1])
        force = tip_force(solver, tensions, direction, magnitude)
        frames.append(simulate(catheter, tensions, [(catheter.length, force)], rng, **sensors))
    return frames


#: Contacts of the multi-contact scenario on the 120 mm catheter: (arc length [m], force [N]).
MULTI_CONTACTS = (
    (0.048, np.array([0.0, -0.12, 0.0])),
    (0.086, np.array([0.08, 0.05, 0.0])),
    (0.12, np.array([-0.06, 0.0, -0.01])),
)


def multi_contact_frames(n_frames: int, rng: np.random.Generator, **sensors) -> list[Frame]:
    """One to three simultaneous contacts at fixed places on the 120 mm catheter."""
    catheter = long_catheter()
    frames = []
    for i in range(n_frames):
        count = 1 + i % 3
        scale = 0.7 + 0.3 * np.cos(0.9 * i)
        contacts = [(s, scale * f) for s, f in MULTI_CONTACTS[:count]]
        tensions = [0.5 + 0.3 * np.sin(0.7 * i), 0.0]
        frames.append(simulate(catheter, tensions, contacts, rng, **sensors))
    return frames


#: Wall normal of the scenario "tip contact on a known wall" (pointing toward the catheter).
WALL_NORMAL = np.array([-0.8, -0.5, -0.33]) / np.linalg.norm([-0.8, -0.5, -0.33])


def back_wall_frames(n_frames: int, rng: np.random.Generator, **sensors) -> list[Frame]:
    """Tip contact of Back et al.'s catheter on a wall of known normal, with friction."""
    catheter = frictionless(presets.back2016())
    u = np.cross(WALL_NORMAL, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    v = np.cross(WALL_NORMAL, u)
    frames = []
    for i in range(n_frames):
        phase = 2 * np.pi * i / n_frames
        tensions = [0.3 + 0.2 * np.cos(phase), 0.0, 0.2 + 0.15 * np.sin(phase), 0.0]
        magnitude = 0.03 + 0.03 * (1 + np.sin(0.5 * phase))
        friction = 0.2 * (np.cos(1.3 * phase) * u + np.sin(1.3 * phase) * v)  # within mu = 0.3
        force = magnitude * (WALL_NORMAL + friction)
        frames.append(simulate(catheter, tensions, [(catheter.length, force)], rng, **sensors))
    return frames
