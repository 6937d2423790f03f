"""What a converged state leaves for the next call of the simulator, and what that call makes of it.

The memory (:class:`Memory`) holds the shape, the contact forces, the stick points, the contact
states and the drives of the last states. The next call counts slip from the stick points moved
with their obstacles (:func:`stick_points`), starts from the states extrapolated along its drive
(:func:`predicted_start`, :mod:`models.predictor`) and keeps the candidates' query bounds of the
obstacles that did not move (:func:`unmoved_bounds`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .chain import PRBChain
from .configuration import Configuration
from .predictor import extrapolation_weights
from .simulation_setup import CallSetup
from .statics import JOINT_RANGE

__all__ = [
    "Memory",
    "StickPoints",
    "committed",
    "drive_vector",
    "exit_relative",
    "predicted_start",
    "stick_points",
    "unmoved_bounds",
]


@dataclass
class Memory:
    """What a state leaves for the next call: the shape, forces and stick points."""

    q: np.ndarray
    forces: dict = field(default_factory=dict)  # (sample, obstacle) -> force in the chain frame
    anchors: dict = field(default_factory=dict)  # (sample, obstacle) -> (world point, pose)
    poses: list = field(default_factory=list)  # (reference point, rotation) of each obstacle
    #: Contact state ("off", "stick", "slide") and sliding direction of each candidate at the
    #: converged state: the first iteration of the next call tries them before the QP.
    states: dict = field(default_factory=dict)
    sliding: dict = field(default_factory=dict)
    #: What drove the state (inputs, loads, obstacle poses) as one vector, and the drives,
    #: shapes and forces of up to three states before it, latest first (models.predictor).
    drive: np.ndarray | None = None
    history: tuple = ()
    #: Chain arc length at the introducer's exit in the state [m] (the history's: 4th entry).
    exit_arc_length: float = 0.0
    configuration: Configuration | None = None  # at q, with its kinematics
    seen: dict = field(default_factory=dict)  # the candidates' query bounds (models.candidates)


class StickPoints:
    """Stick points by (sample, obstacle) key, looked up only for the candidates that ask.

    Args:
        moved: Per obstacle, every sample point at the start of the call moved with the
            obstacle since the previous call, (n_samples, 3) [m].
        active: Which samples are out of the introducer, (n_samples,) bool.
        held: Stick points of the contacts that held at the previous call [m].
    """

    def __init__(self, moved: list[np.ndarray], active: np.ndarray, held: dict) -> None:
        self._moved = moved
        self._active = active
        self._held = held

    def __contains__(self, key: object) -> bool:
        if key in self._held:
            return True
        if not isinstance(key, tuple) or len(key) != 2:
            return False
        sample, obstacle = int(key[0]), int(key[1])
        return bool(self._active[sample]) and 0 <= obstacle < len(self._moved)

    def __getitem__(self, key: tuple[int, int]) -> np.ndarray:
        point = self._held.get(key)
        if point is not None:
            return point
        if key not in self:
            raise KeyError(key)
        return self._moved[key[1]][key[0]]


def committed(  # noqa: PLR0913
    previous: Memory | None,
    q: np.ndarray,
    forces: dict,
    geometry: dict,
    directions: dict,
    drive: np.ndarray,
    obstacles: Sequence,
    exit_arc_length: float,
) -> Memory:
    """The memory of a converged state: shape, forces, stick points, contact states.

    Args:
        previous: The memory of the state before it (its drive and shape join the history).
        q: Joint angles [rad].
        forces: Contact forces by (sample, obstacle) key, chain frame [N].
        geometry: The candidates' (point [m], gap [m], normal) by key.
        directions: Contact states and sliding directions (models.contact_step).
        drive: The state's drive (:func:`drive_vector`).
        obstacles: The environment's obstacles, at their poses of this state.
        exit_arc_length: Chain arc length at the introducer's exit [m].
    """
    kept = {key: force for key, force in forces.items() if geometry[key][2] @ force > 0.0}
    anchors = {key: geometry[key][0].copy() for key in kept}
    poses = [(o.reference_point, o.rotation) for o in obstacles]
    states = {key: directions.get("states", {}).get(key, "off") for key in geometry}
    sliding = {key: v for key, v in directions.get("sliding", {}).items() if key in kept}
    history: tuple = ()
    if previous is not None and previous.drive is not None:
        last = (previous.drive, previous.q, previous.forces, previous.exit_arc_length)
        history = (last, *previous.history[:2])
    return Memory(q.copy(), kept, anchors, poses, states, sliding, drive, history, exit_arc_length)


def stick_points(
    points: np.ndarray, memory: Memory | None, obstacles: Sequence, active: np.ndarray
) -> StickPoints:
    """Where each sample point's slip counts from in this call (per obstacle).

    A contact that held at the previous call slips from where it stuck; any other point
    from where it was at the start of this call. Both ride along with their obstacle's
    motion since the previous call, so that slip is relative to the obstacle.

    Args:
        points: Every sample point at the start of the call, base frame, (n_samples, 3) [m].
        memory: The previous call's memory, or ``None``.
        obstacles: The environment's obstacles, at their poses now.
        active: Indices of the samples out of the introducer.
    """
    moved, held = [], {}
    for o, obstacle in enumerate(obstacles):
        if memory is None:
            moved.append(points)
            continue
        reference0, rotation0 = memory.poses[o]
        turn = obstacle.rotation @ rotation0.T
        moved.append((points - reference0) @ turn.T + obstacle.reference_point)
        for key, point in memory.anchors.items():
            if key[1] == o:
                held[key] = turn @ (point - reference0) + obstacle.reference_point
    out = np.zeros(len(points), dtype=bool)
    out[active] = True
    return StickPoints(moved, out, held)


def unmoved_bounds(seen: dict, poses: list, obstacles: Sequence) -> dict:
    """The query bounds of the obstacles that did not move since ``poses``, copied.

    Args:
        seen: Per obstacle index, (the obstacle queried, points [m], gaps [m]).
        poses: (reference point, rotation) of each obstacle when they were kept.
        obstacles: The environment's obstacles now.
    """
    out = {}
    for o, (queried, points, gaps) in seen.items():
        if o >= len(obstacles) or obstacles[o] is not queried:
            continue  # another obstacle now
        obstacle = obstacles[o]
        reference, rotation = poses[o]
        if np.array_equal(obstacle.reference_point, reference) and np.array_equal(
            obstacle.rotation, rotation
        ):
            out[o] = (points.copy(), gaps.copy())
    return out


def drive_vector(setup: CallSetup, obstacles: Sequence) -> np.ndarray:
    """Inputs, user loads and obstacle poses of a call as one vector (for the predictor)."""
    parts = [setup.tensions, [setup.insertion, setup.roll], *setup.user_arrays[:3]]
    for obstacle in obstacles:
        parts += [obstacle.reference_point, obstacle.rotation.ravel()]
    return np.concatenate([np.ravel(part) for part in parts])


def predicted_start(
    memory: Memory | None,
    drive: np.ndarray,
    chain: PRBChain,
    first_coordinate: int,
    exit_arc_length: float,
) -> tuple[Configuration, dict] | None:
    """Start extrapolated from the last states when the drive keeps its direction.

    See :mod:`models.predictor`: the shape through up to four states (the cubic), each
    contact force through the latest of them that carry it. On a tension ramp the parabola
    through three states left a pressed tip's force 1e-8 of itself off and a free shape
    ~3e-12 rad off, which the equilibrium tolerance (1e-9 of the torques) does not accept;
    the cubic mostly does, one evaluation fewer.

    Args:
        memory: The previous call's memory, or ``None``.
        drive: This call's drive (:func:`drive_vector`).
        chain: The simulator's chain.
        first_coordinate: First free joint coordinate (the ones before are clamped).
        exit_arc_length: Chain arc length at the introducer's exit in this call [m].

    Returns:
        The start configuration and forces, or None (start from the previous state).
    """
    if memory is None or memory.drive is None:
        return None
    states = [(memory.drive, memory.q, memory.forces, memory.exit_arc_length), *memory.history]
    drives = [state[0] for state in states]
    weights = extrapolation_weights(drives, drive)
    if weights is None:
        return None
    q = sum(
        w * exit_relative(state[1], state[3], exit_arc_length, chain)
        for w, state in zip(weights, states)
    )
    assert isinstance(q, np.ndarray)
    q[:first_coordinate] = 0.0
    if float(np.abs(q).max(initial=0.0)) > JOINT_RANGE:
        return None
    # Each force from the states that carry it (the latest ones in a row).
    by_count: dict[int, np.ndarray | None] = {1: None, len(states): weights}
    forces = {}
    for key, force in memory.forces.items():
        count = 1
        while count < len(states) and key in states[count][2]:
            count += 1
        if count not in by_count:
            by_count[count] = extrapolation_weights(drives[:count], drive)
        used = by_count[count]
        if used is None:
            forces[key] = force
        else:
            forces[key] = sum(w * state[2][key] for w, state in zip(used, states))
    return Configuration(chain, q), forces


def exit_relative(q: np.ndarray, exit_then: float, exit_now: float, chain: PRBChain) -> np.ndarray:
    """Joint angles of a state with their bending profile moved along with the introducer's exit.

    With insertion, the shape near the exit moves with the exit (the catheter pushed along a
    vessel keeps its shape in space while its material advances), not with the material: the
    joint at a distance d from the exit now gets the curvature (angle per bending length) of
    the material that was at d from the exit then, interpolated (held at the ends). A joint
    bends over the free part of its segment (the whole segment, or, for the one the exit cuts,
    the part out of the introducer: its stiffness is raised by the segment over that part,
    :func:`models.simulation_setup.call_setup`), so its angle is the curvature times that part,
    and its curvature sits at that part's middle; the joints inside the introducer have none.
    The predicted start of a call only, never a state.

    Args:
        q: Joint angles of a state [rad], (nv,).
        exit_then: Chain arc length at the exit in that state [m].
        exit_now: Chain arc length at the exit now [m].
        chain: The simulator's chain.

    Returns:
        The moved joint angles [rad], (nv,); ``q`` itself if the exit did not move.
    """
    if exit_then == exit_now:
        return q
    length_then, middle_then = _free_parts(chain, exit_then)
    length_now, middle_now = _free_parts(chain, exit_now)
    bent = length_then > 0.0
    curvature = q.reshape(chain.n_links, chain.dof_per_joint)[bent] / length_then[bent, None]
    then = middle_then[bent] - exit_then  # distances from the exit [m]
    now = middle_now - exit_now
    moved = [np.interp(now, then, column) for column in curvature.T]  # [rad/m]
    return (np.column_stack(moved) * length_now[:, None]).ravel()


def _free_parts(chain: PRBChain, exit_arc_length: float) -> tuple[np.ndarray, np.ndarray]:
    """Bending length of each segment out of the introducer and its middle (chain arc lengths).

    The part out of the introducer, at least 1e-9 of the length as the stiffened joint's
    (:func:`models.simulation_setup.call_setup`; an exit a rounding error below a bound), zero
    inside [m].
    """
    bounds = chain.segment_bounds
    start = np.maximum(bounds[:-1], exit_arc_length)
    free = bounds[1:] - start
    floor = 1e-9 * chain.catheter.length
    return np.where(free > 0.0, np.maximum(free, floor), 0.0), 0.5 * (start + bounds[1:])
