r"""Quasi-static contact simulation: the catheter pushing on walls, vessels and tissue.

The plant for closed-loop steering and a source of realistic contact data. Each call of
:meth:`ContactSimulator.solve` finds the equilibrium of the PRB chain under its tendon tensions,
gravity, user loads and the contact forces of the environment (:class:`models.Environment`),
which the simulator finds itself, anywhere on the body or at the tip.

Formulation. Candidate contact points are sampled along the free part of the backbone (every
joint, the middle of every link, the tip); the catheter's surface is the tube of its outer
radius, so a candidate's gap is its centreline distance to an obstacle minus that radius (at the
tip, the same distance is that of the hemispherical cap). Newton's method on the statics
residual is combined, at every iteration, with a small convex QP in the contact forces
:math:`f_c = \lambda_c n_c + f_{t,c}`: with the linearized equilibrium
:math:`\Delta q = H^{-1}(G^T (f - f_0) - r)`, the gaps and tangential slips after the step are
:math:`w = A f + b`, :math:`A = G H^{-1} G^T`, and

.. math::

    \min_f \tfrac12 f^T A f + b^T f \quad\text{s.t.}\quad \lambda_c \ge 0, \quad
    |e_k \cdot f_{t,c}| \le \mu_c \hat\lambda_c

whose optimality conditions are exactly unilateral contact (:math:`0 \le \lambda \perp
g \ge 0`) and Tresca friction by maximum dissipation (stick, :math:`w_t = 0`, inside the
friction polygon; slip against the force on its boundary). The friction bound
:math:`\hat\lambda` is the normal force of the previous iteration, so that at convergence the
law is Coulomb's. A sticking contact's polygon has 16 sides (within 2 % of the circle); a
sliding one is bounded exactly along its friction direction, whose rotation with the slip is
linearized. The contact states (off, sticking, sliding) of the last iteration, or of the last
call, are tried first: the contact laws as equations in those states, on the candidates they
involve only (the others must stay open), which removes the bound's lag (Newton then converges
quadratically); the QP decides again when the answer leaves the states. Slip is
counted from where each contact point was at the previous call (moved with its obstacle), which
makes the result path-dependent, with stick-slip hysteresis. A compliant obstacle's tissue law
:math:`\lambda = F(\delta)` enters the same QP linearized, as :math:`\tfrac12 \lambda^2 / k +
e \lambda` (for a linear tissue this is exact). Rigid walls have no penalty stiffness. The
contact laws of one iteration are in :mod:`models.contact_step`.

Robustness. A normal force turns with a curved wall's normal; its stiffness
:math:`\lambda\, \partial n / \partial x` enters Newton's matrix (and the friction force's
turn with the tangent plane, in the state equations). A catheter pressed hard by
its walls may have an indefinite free stiffness though the contacts hold it: springs along the
pushing contacts' normals (zero at convergence), a shift or the symmetric part of the tangent
keep the QP convex for the step only. Steps that would land deep inside a rigid wall are
shortened; a call that does not converge is retried in 2, 4 and 8 sub-steps of its inputs. A
converged state must be stable with its contacts: the stiffness positive definite on the
motions that keep the pushing rigid contacts on their walls (sticking ones in place, sliding
ones on their slip lines).

Speed. A call whose drive (inputs, loads, obstacle poses) moves along the line of the last
changes starts from the states extrapolated along it (:mod:`models.predictor`), so a warm step
of a ramp or a moving wall usually takes one or two Newton iterations. An iterate whose residual
and contact laws hold and whose Newton step is below the tolerance is the state (its step is
not taken and tested again). The tangent is assembled densely and factorized once per iterate
(Cholesky when symmetric, :mod:`models.newton_matrix`), and that factorization also answers the
stability test. Sample points of 1-Lipschitz obstacles are queried only while their last gap,
less how far they moved, is within the candidate margin; curved obstacles' normal derivatives
are probed in the same query (:mod:`models.normal_gradients`).

Insertion and roll. The chain is built once for the longest free length the insertion range
allows; the part still inside the introducer is clamped straight (its joints are removed from
the unknowns), and the joint whose segment the introducer's exit cuts is stiffened to the
free part of its segment, so that the shape changes continuously with the insertion. Arc
lengths given to and returned by the simulator count from the introducer's exit; the catheter's
material (sensors fixed on it) moves with the insertion. Roll turns the whole catheter about the
base axis.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ._validation import finite_array, finite_float, positive_float
from .catheter import Catheter
from .chain import PRBChain
from .configuration import Configuration
from .contact_step import ContactStep, _norm
from .environment import Environment
from .exceptions import ConvergenceError, ParameterError
from .loads import PointLoad, check_loads
from .newton_matrix import NewtonMatrix
from .obstacles import Plane, Sphere, Vessel
from .predictor import extrapolation_weights
from .statics import JOINT_RANGE, StaticsSolver

__all__ = ["ContactSimulator", "SimulatedContact", "SimulatedShape", "SimulationState"]

#: Largest change of one joint angle in one iteration [rad] (as in the statics).
_MAX_JOINT_STEP = 0.2
#: Converged when the last step moved no joint by more than this [rad] and no contact force
#: by more than this share of the largest.
_STEP_TOLERANCE = 1e-8
#: Shifts of the tangent tried when its contact QP is not convex, relative to its largest
#: diagonal entry [-].
_SHIFTS = (0.0, 1e-3, 1e-2, 1e-1)
#: Largest penetration of a rigid wall (or force-gap mismatch) in a converged state [m].
_GAP_TOLERANCE = 1e-9
#: Largest excess of a friction force over mu times its normal force in a converged state [N].
_CONE_TOLERANCE = 1e-9
#: A candidate whose normal force is below this share of the largest is not reported [-].
_FORCE_FLOOR = 1e-9
#: Obstacles whose signed distance changes no faster than the point moves (1-Lipschitz: the
#: distance to a plane or a sphere, a vessel's largest r(sigma) - |p - c(sigma)|). Exact
#: types: a subclass may redefine the distance.
_LIPSCHITZ = (Plane, Sphere, Vessel)


def extended_catheter(catheter: Catheter, extra: float) -> Catheter:
    """The catheter with ``extra`` [m] more of its proximal section: what insertion pushes out.

    Tendon anchors and helix starts move distally with the material.
    """
    if extra == 0.0:
        return catheter
    sections = list(catheter.sections)
    sections[0] = replace(sections[0], length=sections[0].length + extra)
    tendons = [
        replace(
            tendon,
            anchor=None if tendon.anchor is None else tendon.anchor + extra,
            helix_start=tendon.helix_start + extra if tendon.helix_pitch else tendon.helix_start,
        )
        for tendon in catheter.tendons
    ]
    return Catheter(
        length=catheter.length + extra,
        outer_diameter=catheter.outer_diameter,
        sections=tuple(sections),
        tendons=tuple(tendons),
        name=catheter.name,
    )


def _rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class SimulatedContact:
    """One contact the simulator found.

    Attributes:
        arc_length: Where on the catheter, from the introducer's exit [m].
        position: Centreline point in the base frame [m], (3,).
        force: Force of the obstacle on the catheter, base frame [N], (3,).
        normal: Obstacle normal at the contact, into free space, (3,).
        penetration: Depth of the catheter's surface in the obstacle [m] (0 for rigid walls
            up to the tolerance; the tissue's indentation for compliant ones).
        sliding: Whether the contact slips (its friction force is on the cone).
        obstacle: Index of the obstacle in ``Environment.obstacles``.
    """

    arc_length: float
    position: np.ndarray
    force: np.ndarray
    normal: np.ndarray
    penetration: float
    sliding: bool
    obstacle: int


class SimulatedShape:
    """The catheter's shape in a simulated state, queried like :class:`models.Equilibrium`.

    Arc lengths count from the introducer's exit, in [0, free_length]; positions and rotations
    are in the base frame (the exit, before roll).

    Attributes:
        chain: The chain of the longest free length (its material).
        q: Joint angles of that chain [rad] (zero inside the introducer).
        free_length: Length out of the introducer [m].
        roll: Roll about the base axis [rad].
    """

    def __init__(self, chain: PRBChain, q: np.ndarray, exit_arc_length: float, roll: float):
        self.chain = chain
        self.q = q
        self.configuration = Configuration(chain, q)
        self.exit_arc_length = exit_arc_length
        self.free_length = chain.catheter.length - exit_arc_length
        self.roll = roll
        self._rotation = _rotation_z(roll)

    def _chain_arc_lengths(self, arc_lengths: object) -> np.ndarray:
        ndim = np.ndim(arc_lengths)  # type: ignore[arg-type]  # any input; checked below
        s = np.atleast_1d(finite_array(arc_lengths, "arc_lengths", [None] * ndim))
        if s.ndim != 1:
            raise ParameterError(f"arc_lengths: expected a scalar or 1-D array, got {s.shape}")
        if np.any(s < 0.0) or np.any(s > self.free_length * (1 + 1e-9)):
            raise ParameterError(
                f"arc_lengths: must lie in [0, {self.free_length:g}] m (the free length out of "
                f"the introducer), got {s[(s < 0) | (s > self.free_length)][0]:g}"
            )
        return np.minimum(s, self.free_length) + self.exit_arc_length

    def positions(self, arc_lengths: object) -> np.ndarray:
        """Backbone positions in the base frame, (N, 3) [m]."""
        p = self.configuration.positions(self._chain_arc_lengths(arc_lengths))
        p[:, 2] -= self.exit_arc_length
        return p @ self._rotation.T

    def rotations(self, arc_lengths: object) -> np.ndarray:
        """Rotations body-to-base, (N, 3, 3)."""
        return self._rotation @ self.configuration.rotations(self._chain_arc_lengths(arc_lengths))

    def tangents(self, arc_lengths: object) -> np.ndarray:
        """Unit backbone tangents, (N, 3)."""
        return self.rotations(arc_lengths)[:, :, 2]

    def curvatures(self, arc_lengths: object) -> np.ndarray:
        """Body-frame curvatures (u1, u2, twist), (N, 3) [1/m]."""
        return self.configuration.curvatures(self._chain_arc_lengths(arc_lengths))

    @property
    def tip_position(self) -> np.ndarray:
        """Tip position, (3,) [m]."""
        return self.positions([self.free_length])[0]

    @property
    def tip_rotation(self) -> np.ndarray:
        """Tip rotation, tip frame to base frame, (3, 3)."""
        return self.rotations([self.free_length])[0]


@dataclass
class SimulationState:
    """A quasi-static state of the catheter in its environment.

    Attributes:
        equilibrium: The shape (:class:`SimulatedShape`).
        contacts: The contacts, each a :class:`SimulatedContact`.
        converged: Whether every convergence test passed (a state that did not raises
            :class:`models.ConvergenceError` unless ``solve(..., raise_on_failure=False)``).
        residual: Infinity norm of the equilibrium residual [N*m].
        complementarity: Largest violation of unilateral contact: rigid penetration [m] and
            force times gap over the force scale [m], whichever is larger.
        cone: Largest excess of a friction force over mu times its normal force [N].
        iterations: Newton-QP iterations.
        tensions: Proximal tendon tensions [N].
        insertion: Insertion [m].
        roll: Roll [rad].
        solve_time: Wall time [s].
    """

    equilibrium: SimulatedShape
    contacts: list[SimulatedContact]
    converged: bool
    residual: float
    complementarity: float
    cone: float
    iterations: int
    tensions: np.ndarray
    insertion: float
    roll: float
    solve_time: float = 0.0
    message: str = ""

    @property
    def total_contact_force(self) -> np.ndarray:
        """Sum of the contact forces on the catheter, base frame [N], (3,)."""
        return np.sum([c.force for c in self.contacts], axis=0) if self.contacts else np.zeros(3)


@dataclass
class _Memory:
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
    #: shapes and forces of up to two states before it, latest first (models.predictor).
    drive: np.ndarray | None = None
    history: tuple = ()
    configuration: Configuration | None = None  # at q, with its kinematics
    seen: dict = field(default_factory=dict)  # the candidates' query bounds (_candidates)


class ContactSimulator:
    """Quasi-static catheter in an environment: finds the contacts and their forces.

    Args:
        catheter: The catheter.
        environment: Its environment (:class:`models.Environment`, or a list of obstacles).
        n_links: Links over the catheter's nominal length (the chain for the longest
            insertion has proportionally more).
        insertion_range: Smallest and largest insertion [m] (free length = length +
            insertion); ``(0, 0)`` for a fixed free length.
        gravity: Gravity in the base frame [m/s^2], or ``None``.
        samples_per_link: Candidate contact points per link (plus the tip).
        tolerance: Relative tolerance of the equilibrium residual (as
            :class:`models.StaticsSolver`).
        max_iterations: Newton-QP iterations per call.
        qp_solver: qpsolvers backend for the contact QP (dense, small).
    """

    def __init__(
        self,
        catheter: Catheter,
        environment: Environment | Sequence,
        n_links: int = 50,
        *,
        insertion_range: tuple[float, float] = (0.0, 0.0),
        gravity: Sequence[float] | np.ndarray | None = None,
        samples_per_link: int = 2,
        tolerance: float = 1e-9,
        max_iterations: int = 60,
        qp_solver: str = "daqp",
    ) -> None:
        if not isinstance(catheter, Catheter):
            raise ParameterError(f"catheter: expected a Catheter, got {type(catheter).__name__}")
        if not isinstance(environment, Environment):
            environment = Environment(list(environment))
        self.catheter = catheter
        self.environment = environment
        low, high = (finite_float(x, "insertion_range") for x in insertion_range)
        if low > high:
            raise ParameterError(f"insertion_range: lower {low:g} m above upper {high:g} m")
        if catheter.length + low <= 0.0:
            raise ParameterError(
                f"insertion_range: the free length {catheter.length:g} + {low:g} m must stay > 0"
            )
        self.insertion_range = (low, high)
        if isinstance(n_links, bool) or not isinstance(n_links, int) or n_links < 1:
            raise ParameterError(f"n_links: expected an integer >= 1, got {n_links!r}")
        total = max(1, round(n_links * (catheter.length + high) / catheter.length))
        self.chain = extended_catheter(catheter, high).discretize(total)
        self._statics = StaticsSolver(self.chain, tolerance=positive_float(tolerance, "tolerance"))
        self.gravity = None if gravity is None else finite_array(gravity, "gravity", [3])
        if isinstance(samples_per_link, bool) or not isinstance(samples_per_link, int):
            raise ParameterError(f"samples_per_link: expected an integer, got {samples_per_link!r}")
        if samples_per_link < 1:
            raise ParameterError(f"samples_per_link: must be >= 1, got {samples_per_link}")
        if isinstance(max_iterations, bool) or not isinstance(max_iterations, int):
            raise ParameterError(f"max_iterations: expected an integer, got {max_iterations!r}")
        if max_iterations < 1:
            raise ParameterError(f"max_iterations: must be >= 1, got {max_iterations}")
        self.max_iterations = max_iterations
        self.qp_solver = str(qp_solver)
        chain = self.chain
        fractions = np.arange(samples_per_link) / samples_per_link
        samples = chain.joint_arc_lengths[:, None] + chain.link_lengths[:, None] * fractions
        self._samples = np.append(samples.ravel(), chain.catheter.length)  # chain arc lengths
        self.radius = 0.5 * catheter.outer_diameter
        #: Force that bends the stiffest section by about a radian over the length [N]: the
        #: scale below which a contact force is rounding (1e-12 of it) and against which
        #: complementarity is weighted.
        self.force_scale = max(s.bending_stiffness for s in catheter.sections) / catheter.length**2
        self._contact = ContactStep(
            environment, self.chain, self._samples, self.radius, self.force_scale, self.qp_solver
        )
        self._memory: _Memory | None = None
        #: Inputs of the last converged call: tensions [N], insertion [m], roll [rad] (at rest:
        #: no tension, the insertion in range nearest to none, no roll).
        self._inputs = (np.zeros(catheter.n_tendons), min(max(0.0, low), high), 0.0)

    def reset(self) -> None:
        """Forget the previous state (warm start, stick points)."""
        self._memory = None
        low, high = self.insertion_range
        self._inputs = (np.zeros(self.catheter.n_tendons), min(max(0.0, low), high), 0.0)

    # ------------------------------------------------------------------------------ solve
    def solve(
        self,
        tensions: Sequence[float] | np.ndarray,
        insertion: float = 0.0,
        roll: float = 0.0,
        loads: Sequence[PointLoad] | PointLoad = (),
        *,
        raise_on_failure: bool = True,
    ) -> SimulationState:
        """Quasi-static equilibrium with the environment, from the previous call's state.

        Args:
            tensions: Proximal tendon tensions [N].
            insertion: Catheter pushed out of the introducer [m], within ``insertion_range``.
            roll: Rotation of the catheter about the base axis [rad].
            loads: Extra point loads (arc lengths from the introducer's exit, base frame).
            raise_on_failure: Raise :class:`models.ConvergenceError` when the state does not
                converge (default); ``False`` returns it with ``converged=False``.

        Returns:
            The state; it becomes the start (and the stick reference) of the next call.
        """
        start = time.perf_counter()
        setup = self._setup(tensions, insertion, roll, loads)
        state = self._advance(setup)
        if not state.converged:
            # A large change of the inputs in one call (an insertion step that drives the tip
            # deep into a wall) can defeat the linearization: go there in smaller steps from
            # the previous state, the inputs interpolated (obstacles stay where they are now).
            previous = self._inputs
            for pieces in (2, 4, 8):
                saved = self._memory
                for k in range(1, pieces + 1):
                    t = k / pieces
                    part = self._setup(
                        previous[0] + t * (setup.tensions - previous[0]),
                        previous[1] + t * (setup.insertion - previous[1]),
                        previous[2] + t * (setup.roll - previous[2]),
                        loads,
                    )
                    state = self._advance(part)
                    if not state.converged:
                        break
                if state.converged:
                    break
                self._memory = saved
        state.solve_time = time.perf_counter() - start
        if not state.converged:
            if raise_on_failure:
                raise ConvergenceError(
                    f"contact simulation did not converge: {state.message}",
                    residual=state.residual,
                    iterations=state.iterations,
                )
            return state
        self._inputs = (setup.tensions.copy(), setup.insertion, setup.roll)
        return state

    def _advance(self, setup: _Setup) -> SimulationState:
        """One quasi-static step from the previous state; commits it when it converged."""
        memory = self._memory
        q = np.zeros(self.chain.nv) if memory is None else memory.q.copy()
        q[: setup.first_coordinate] = 0.0
        forces = {} if memory is None else dict(memory.forces)
        # One forward kinematics serves the clearance check, the anchors and the first iterate
        # (the last state's own, when the introducer's exit did not move).
        configuration = None if memory is None else memory.configuration
        if configuration is None or not np.array_equal(configuration.q, q):
            configuration = Configuration(self.chain, q)
        self._check_clear(configuration, setup)
        anchors = self._anchors(configuration, memory, setup)
        drive = self._drive(setup)
        predicted = self._predicted(memory, drive, setup)
        # Per obstacle, where each sample was last queried and its gap (_candidates), kept
        # from the previous calls while the obstacle stays where it was.
        seen = {} if memory is None else self._unmoved(memory.seen, memory.poses)
        for start in ([predicted] if predicted else []) + [(configuration, forces)]:
            directions: dict = {}  # friction directions, contact states (models.contact_step)
            if memory is not None:
                directions = {"states": dict(memory.states), "sliding": dict(memory.sliding)}
            state, q, new_forces, geometry = self._iterate(
                start[0], dict(start[1]), anchors, directions, setup, seen
            )
            if state.converged:
                self._commit(q, new_forces, geometry, directions, drive)
                assert self._memory is not None
                self._memory.configuration = state.equilibrium.configuration
                # With the obstacles they were queried on (the list may be edited).
                self._memory.seen = {
                    o: (self.environment.obstacles[o], *v) for o, v in seen.items()
                }
                break
            # A prediction that did not converge: again from the previous state itself.
        return state

    def _unmoved(self, seen: dict, poses: list) -> dict:
        """The query bounds of the obstacles that did not move since ``poses``, copied."""
        out = {}
        obstacles = self.environment.obstacles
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

    def _drive(self, setup: _Setup) -> np.ndarray:
        """Inputs, user loads and obstacle poses of a call as one vector (for the predictor)."""
        parts = [setup.tensions, [setup.insertion, setup.roll], *setup.user_arrays[:3]]
        for obstacle in self.environment.obstacles:
            parts += [obstacle.reference_point, obstacle.rotation.ravel()]
        return np.concatenate([np.ravel(part) for part in parts])

    def _predicted(self, memory: _Memory | None, drive: np.ndarray, setup: _Setup):  # noqa: ANN202
        """Start extrapolated from the last states when the drive keeps its direction.

        See :mod:`models.predictor`. Returns the start configuration and forces, or None
        (start from the previous state).
        """
        if memory is None or memory.drive is None:
            return None
        states = [(memory.drive, memory.q, memory.forces), *memory.history]
        weights = extrapolation_weights([d for d, _, _ in states], drive)
        if weights is None:
            return None
        q = sum(w * state[1] for w, state in zip(weights, states))
        assert isinstance(q, np.ndarray)
        q[: setup.first_coordinate] = 0.0
        if float(np.max(np.abs(q), initial=0.0)) > JOINT_RANGE:
            return None
        # Each force from the states that carry it (as many as the weights use).
        by_count: dict[int, np.ndarray | None] = {len(weights): weights}
        if len(weights) == 3:
            by_count[2] = extrapolation_weights([d for d, _, _ in states[:2]], drive)
        forces = {}
        for key, force in memory.forces.items():
            count = 1
            while count < len(weights) and key in states[count][2]:
                count += 1
            used = by_count.get(count)
            if used is None:
                forces[key] = force
            else:
                forces[key] = sum(w * state[2][key] for w, state in zip(used, states))
        return Configuration(self.chain, q), forces

    # --------------------------------------------------------------------------- internals
    def _setup(self, tensions, insertion, roll, loads) -> _Setup:  # noqa: ANN001
        chain = self.chain
        tension = chain.check_tensions(tensions)
        insertion = finite_float(insertion, "insertion")
        low, high = self.insertion_range
        if not low - 1e-12 <= insertion <= high + 1e-12:
            raise ParameterError(
                f"insertion: must lie in the insertion range [{low:g}, {high:g}] m, got "
                f"{insertion:g} (set insertion_range when building the simulator)"
            )
        roll = finite_float(roll, "roll")
        exit_arc_length = min(max(high - insertion, 0.0), chain.catheter.length)
        bounds = chain.segment_bounds
        first = int(np.searchsorted(bounds[1:], exit_arc_length, side="right"))
        first = min(first, chain.n_links - 1)
        stiffness = np.array(chain.joint_stiffness)
        free_part = bounds[first + 1] - max(exit_arc_length, bounds[first])
        # The joint whose segment the exit cuts bends only over the free part of it.
        stiffness[first] *= chain.segment_lengths[first] / max(
            free_part, 1e-9 * chain.catheter.length
        )
        rotation = _rotation_z(roll)
        gravity = None if self.gravity is None else rotation.T @ self.gravity
        user = []
        free_length = _FreeLength(chain.catheter.length - exit_arc_length)
        for load in check_loads(free_length, loads)[0]:  # type: ignore[arg-type]  # duck-typed
            user.append(
                replace(
                    load,
                    arc_length=load.arc_length + exit_arc_length,
                    force=load.force if load.follower else rotation.T @ load.force,
                    moment=load.moment if load.follower else rotation.T @ load.moment,
                )
            )
        active = np.flatnonzero(self._samples >= exit_arc_length)
        user_arrays = (
            np.array([load.arc_length for load in user], dtype=float),
            np.array([load.force for load in user]).reshape(-1, 3),
            np.array([load.moment for load in user]).reshape(-1, 3),
            np.array([load.follower for load in user], dtype=bool),
        )
        return _Setup(
            tension,
            insertion,
            roll,
            rotation,
            exit_arc_length,
            first * chain.dof_per_joint,
            stiffness,
            gravity,
            tuple(user),
            active,
            user_arrays,
        )

    def _to_world(self, points: np.ndarray, setup: _Setup) -> np.ndarray:
        shifted = points - np.array([0.0, 0.0, setup.exit_arc_length])
        return shifted @ setup.rotation.T

    def _anchors(
        self, configuration: Configuration, memory: _Memory | None, setup: _Setup
    ) -> _Anchors:
        """Where each sample point's slip counts from in this call (per obstacle).

        A contact that held at the previous call slips from where it stuck; any other point
        from where it was at the start of this call. Both ride along with their obstacle's
        motion since the previous call, so that slip is relative to the obstacle.
        """
        points = self._to_world(configuration.positions(self._samples), setup)
        moved, held = [], {}
        for o, obstacle in enumerate(self.environment.obstacles):
            if memory is None:
                moved.append(points)
                continue
            reference0, rotation0 = memory.poses[o]
            turn = obstacle.rotation @ rotation0.T
            moved.append((points - reference0) @ turn.T + obstacle.reference_point)
            for key, point in memory.anchors.items():
                if key[1] == o:
                    held[key] = turn @ (point - reference0) + obstacle.reference_point
        active = np.zeros(len(self._samples), dtype=bool)
        active[setup.active] = True
        return _Anchors(moved, active, held)

    def _check_clear(self, configuration: Configuration, setup: _Setup) -> None:
        if self._memory is not None:
            return  # later calls: obstacles may move into the catheter, contact pushes it out
        s = self._samples[setup.active]
        points = self._to_world(configuration.positions(s), setup)
        self.environment.check_clear(points, self.radius, where=s - setup.exit_arc_length)

    def _iterate(  # noqa: PLR0913
        self, configuration, forces: dict, anchors: _Anchors, directions: dict, setup, seen: dict
    ):  # noqa: ANN001, ANN202
        chain = self.chain
        q = configuration.q
        free = setup.first_coordinate
        # Candidates: points within the margin of an obstacle. It covers twice the largest
        # displacement of the last step, at least a quarter of the radius; a point that still
        # ends up inside an obstacle is a candidate at the next iteration (its negative gap
        # makes the QP push it out).
        margin = max(0.25 * self.radius, 2e-4)  # [m]
        last_step = np.inf
        points = previous_points = None
        normals: dict = {}  # the obstacle normal each contact force was found with
        gradients = self._contact.normal_gradients()  # normal derivatives at contact points
        message = "iteration limit reached"
        for iteration in range(self.max_iterations + 1):
            if configuration is None:
                configuration = Configuration(chain, q)
                points = configuration.positions(self._samples[setup.active])
            elif points is None:
                points = configuration.positions(self._samples[setup.active])
            moved = (
                0.0 if previous_points is None else float(np.max(np.abs(points - previous_points)))
            )
            previous_points = points
            reach = max(margin, min(2.0 * moved, 8.0 * margin))
            keys, geometry = self._candidates(points, forces, setup, reach, seen, gradients)
            forces = self._reseated(forces, normals, geometry)
            problem = self._problem(forces, setup)
            maybe_done = last_step <= _STEP_TOLERANCE
            jacobian = configuration.joint_jacobian
            kinematics = (jacobian[3:].T.reshape(chain.n_links, -1, 3), configuration.frames)
            evaluation = self._statics.evaluate(q, problem, tangent=True, kinematics=kinematics)
            residual = evaluation.residual[free:]
            limit = self._statics.tolerance * evaluation.scale + self._statics._floor
            metrics = self._contact.metrics(keys, geometry, forces)
            r_norm = float(np.max(np.abs(residual), initial=0.0))
            feasible = metrics[0] <= _GAP_TOLERANCE and metrics[1] <= _CONE_TOLERANCE
            if maybe_done and r_norm <= limit and feasible:
                accepted = self._accept(
                    configuration, evaluation, keys, geometry, forces, setup, None, gradients
                )
                if isinstance(accepted, str):
                    message = accepted
                    break
                accepted.iterations = iteration
                accepted.residual, accepted.complementarity, accepted.cone = r_norm, *metrics
                return accepted, q, forces, geometry
            if iteration == self.max_iterations:
                break
            assert evaluation.tangent is not None
            tangent = evaluation.tangent.trailing(free // chain.dof_per_joint)
            step = None
            # Plain LU: pressed on by its contacts, the catheter may be stable with a free
            # tangent that is not (pushed into a bend); stability is checked at the end. Far
            # from equilibrium (the first step of a big change), a tangent too indefinite for
            # the force-space QP is shifted, Levenberg-Marquardt fashion: only the step
            # changes, not the state it converges to.
            # Tendon friction makes the tangent unsymmetric; its symmetric part (an exact
            # residual with an approximate Newton matrix) is tried when that spoils convexity.
            newton = NewtonMatrix(tangent)
            candidates = [(False, s) for s in _SHIFTS]
            if not tangent.symmetric:
                candidates += [(True, s) for s in _SHIFTS]
            for symmetric_part, shift in candidates:
                try:
                    factor = newton.factor(shift, symmetric_part)
                except np.linalg.LinAlgError:
                    continue
                step = self._contact.contact_step(
                    configuration,
                    keys,
                    geometry,
                    forces,
                    anchors,
                    directions,
                    residual,
                    factor,
                    setup,
                    gradients,
                )
                if step is not None:
                    break
            if step is None:
                message = "the contact QP failed (the linearized problem is not convex)"
                break
            dq, new_forces = step
            settled = _step_size(1.0, dq, forces, new_forces)[0] <= _STEP_TOLERANCE
            if r_norm <= limit and feasible and settled:
                # The equilibrium and the contact laws hold here and Newton would move neither
                # the shape nor the forces any more: this iterate is the state (one evaluation
                # fewer than taking the step and testing the next iterate).
                accepted = self._accept(
                    configuration, evaluation, keys, geometry, forces, setup, newton, gradients
                )
                if isinstance(accepted, str):
                    message = accepted
                    break
                accepted.iterations = iteration + 1
                accepted.residual, accepted.complementarity, accepted.cone = r_norm, *metrics
                return accepted, q, forces, geometry
            normals = {key: geometry[key][2] for key in new_forces}
            alpha = min(1.0, _MAX_JOINT_STEP / max(float(np.max(np.abs(dq), initial=0.0)), 1e-300))
            alpha, configuration, points = self._penetration_search(
                q, dq, alpha, geometry, points, setup
            )
            q = q.copy()
            q[free:] += alpha * dq
            last_step, forces = _step_size(alpha, dq, forces, new_forces)
            if float(np.max(np.abs(q), initial=0.0)) > JOINT_RANGE:
                message = "a joint left its range"
                break
        state = self._state(Configuration(chain, q), keys, geometry, forces, setup, iteration)
        state.converged, state.message = False, message
        # What the last evaluated iterate left unmet (not infinities that hide it).
        state.residual = float(np.max(np.abs(residual), initial=0.0))
        state.complementarity, state.cone = metrics
        return state, q, forces, geometry

    def _accept(self, configuration, evaluation, keys, geometry, forces, setup, newton, gradients):  # noqa: ANN001, ANN202, PLR0913
        """The converged state at this iterate, or why it is not stable (a message)."""
        unstable = self._contact.unstable(
            configuration, evaluation, keys, geometry, forces, setup, newton, gradients
        )
        if unstable:
            return unstable
        state = self._state(configuration, keys, geometry, forces, setup, 0)
        state.converged = True
        return state

    def _penetration_search(self, q, dq, alpha, geometry, start, setup):  # noqa: ANN001, ANN202, PLR0913
        """Shorten a step that would push the catheter deep into a rigid wall.

        The contact QP keeps the linearized gaps open; a large step (a big change of the
        inputs) can still land far inside a curved or distant wall, where the next
        linearization is poor (the catheter then looks buckled by a huge contact force). The
        step is halved, at most six times, until no sample point ends more than a tenth of
        the radius deeper than the deepest one now. ``start`` holds the sample points now
        (chain frame) [m]: a step that moves none of them by a tenth of the radius cannot
        land that deep in a plane or a sphere (their signed distances change no faster than
        the point moves), so it is taken without querying them.

        Returns:
            The step length and the configuration at the end of the step with its sample
            points (chain frame), or ``None, None`` if the last halving was not tried.
        """
        current = min((g for _, g, _ in geometry.values()), default=0.0)
        allowed = min(current, 0.0) - 0.1 * self.radius
        s = self._samples[setup.active]
        free = setup.first_coordinate
        rigid = [o for o in self.environment.obstacles if o.tissue is None]
        lipschitz = all(type(o) in _LIPSCHITZ for o in rigid)
        for _ in range(6):
            trial = q.copy()
            trial[free:] += alpha * dq
            configuration = Configuration(self.chain, trial)
            positions = configuration.positions(s)
            if not rigid:
                return alpha, configuration, positions
            if lipschitz:
                moved = positions - start
                # 0.09, not 0.1: a margin for the rounding of the distances [-].
                if float(np.max(np.einsum("ij,ij->i", moved, moved))) < (0.09 * self.radius) ** 2:
                    return alpha, configuration, positions
            points = self._to_world(positions, setup)
            deepest = min(
                (
                    float(np.min(p.distance)) - self.radius
                    for o, p in zip(self.environment.obstacles, self.environment.query(points))
                    if o.tissue is None
                ),
                default=0.0,
            )
            if deepest >= allowed:
                return alpha, configuration, positions
            alpha *= 0.5
        return alpha, None, None

    @staticmethod
    def _reseated(forces: dict, normals: dict, geometry: dict) -> dict:
        """Contact forces carried over to their points' current normals.

        On a curved obstacle the normal turns as the point moves: the normal force follows it
        (a frictionless contact stays frictionless) and the friction force is turned into the
        new tangent plane with its magnitude kept.
        """
        out = {}
        for key, force in forces.items():
            old = normals.get(key)
            if old is None or key not in geometry:
                out[key] = force
                continue
            new = geometry[key][2]
            normal_force = float(old @ force)
            tangential = force - normal_force * old
            turned = tangential - float(new @ tangential) * new
            size, turned_size = _norm(tangential), _norm(turned)
            if turned_size > 0.0:
                turned *= size / turned_size
            out[key] = normal_force * new + turned
        return out

    def _problem(self, forces: dict, setup: _Setup):  # noqa: ANN202
        """The statics problem with the current contact forces as dead point loads."""
        user = setup.user_arrays
        s = np.array([self._samples[k[0]] for k in forces])
        f = np.array([forces[k] for k in forces]).reshape(-1, 3) @ setup.rotation  # R^T f
        problem = self._statics._assemble(
            setup.tensions,
            setup.loads,
            np.concatenate([user[0], s]),
            np.vstack([user[1], f]),
            np.vstack([user[2], np.zeros_like(f)]),
            np.concatenate([user[3], np.zeros(len(s), dtype=bool)]),
            setup.gravity,
        )
        # Set on the fresh problem, not dataclasses.replace: that would validate it again.
        problem.joint_stiffness = setup.stiffness
        return problem

    def _candidates(self, positions, forces, setup, margin, seen, gradients):  # noqa: ANN001, ANN202, PLR0913
        """Sample points near an obstacle (or carrying a force): keys and their geometry.

        ``positions`` are the active sample points in the chain frame [m]. ``seen`` holds,
        per 1-Lipschitz obstacle (:data:`_LIPSCHITZ`), every sample's point (base frame) and
        gap when it was last queried (-inf if never), from this call or, if the obstacle has
        not moved since, the previous ones: a point whose last gap, less how far it moved
        since, is still beyond the margin cannot be near, and is not queried again. The normal
        derivatives at the points carrying a force (the contact QP's curvature stiffness) are
        probed in the same query of a curved obstacle and kept in ``gradients``.
        """
        active = setup.active
        points = self._to_world(positions, setup)
        keys, geometry = [], {}
        for o, obstacle in enumerate(self.environment.obstacles):
            loaded = np.array([k[0] for k in forces if k[1] == o], dtype=int)
            wanted = np.zeros(len(active), dtype=bool)
            if len(loaded):
                # np.isin(active, loaded) for the sorted active indices, without its sort.
                where = np.minimum(np.searchsorted(active, loaded), len(active) - 1)
                wanted[where[active[where] == loaded]] = True
            lipschitz = type(obstacle) in _LIPSCHITZ
            if lipschitz:
                if o not in seen:  # never queried: no bound (-inf)
                    seen[o] = (
                        np.zeros((len(self._samples), 3)),
                        np.full(len(self._samples), -np.inf),
                    )
                last_points, last_gaps = seen[o]
                moved = points - last_points[active]
                reach = last_gaps[active] - np.sqrt(np.einsum("ij,ij->i", moved, moved))
                asked = np.flatnonzero(wanted | (reach < margin))
            else:
                asked = np.arange(len(active))
            if not asked.size:
                continue
            curved = np.flatnonzero(wanted[asked]) if type(obstacle) is not Plane else []
            probes = gradients.probes(points[asked[curved]]) if len(curved) else np.empty((0, 3))
            proximity = obstacle.query(np.vstack([points[asked], probes]))
            if len(curved):
                gradients.keep(
                    [(int(active[asked[c]]), o) for c in curved],
                    points[asked[curved]],
                    proximity.normal[len(asked) :],
                )
            gap = proximity.distance[: len(asked)] - self.radius
            if lipschitz:
                last_points[active[asked]], last_gaps[active[asked]] = points[asked], gap
            for c in np.flatnonzero((gap < margin) | wanted[asked]):
                i = asked[c]
                key = (int(active[i]), o)
                keys.append(key)
                geometry[key] = (points[i], float(gap[c]), proximity.normal[c])
        return keys, geometry

    def _state(self, configuration, keys, geometry, forces, setup, iterations) -> SimulationState:  # noqa: ANN001
        shape = SimulatedShape(
            self.chain, configuration.q.copy(), setup.exit_arc_length, setup.roll
        )
        shape.configuration = configuration  # the same q, its kinematics already computed
        largest = max(((_norm(f)) for f in forces.values()), default=0.0)
        contacts = []
        for key in keys:
            force = forces.get(key)
            if force is None:
                continue
            point, gap, normal = geometry[key]
            normal_force = float(normal @ force)
            if normal_force <= _FORCE_FLOOR * largest or normal_force <= 0.0:
                continue
            obstacle = self.environment.obstacles[key[1]]
            tangential = _norm(force - normal_force * normal)
            mu = obstacle.friction_coefficient
            contacts.append(
                SimulatedContact(
                    arc_length=float(self._samples[key[0]] - setup.exit_arc_length),
                    position=point.copy(),
                    force=force.copy(),
                    normal=normal.copy(),
                    penetration=max(-gap, 0.0),
                    sliding=bool(mu > 0.0 and tangential >= mu * normal_force * (1.0 - 1e-6)),
                    obstacle=key[1],
                )
            )
        contacts.sort(key=lambda c: c.arc_length)
        return SimulationState(
            shape,
            contacts,
            False,
            np.inf,
            np.inf,
            np.inf,
            iterations,
            setup.tensions,
            setup.insertion,
            setup.roll,
        )

    def _commit(  # noqa: PLR0913
        self, q: np.ndarray, forces: dict, geometry: dict, directions: dict, drive: np.ndarray
    ) -> None:
        """Keep the state for the next call: shape, forces, stick points, contact states."""
        kept = {key: force for key, force in forces.items() if geometry[key][2] @ force > 0.0}
        anchors = {key: geometry[key][0].copy() for key in kept}
        poses = [(o.reference_point, o.rotation) for o in self.environment.obstacles]
        states = {key: directions.get("states", {}).get(key, "off") for key in geometry}
        sliding = {key: v for key, v in directions.get("sliding", {}).items() if key in kept}
        memory = self._memory
        history: tuple = ()
        if memory is not None and memory.drive is not None:
            history = ((memory.drive, memory.q, memory.forces), *memory.history[:1])
        self._memory = _Memory(q.copy(), kept, anchors, poses, states, sliding, drive, history)


def _step_size(alpha: float, dq: np.ndarray, forces: dict, new_forces: dict) -> tuple:
    """How far a step of length ``alpha`` moves, and the forces after it.

    Returns:
        The larger of the largest joint change [rad] and the largest force change relative to
        the largest force after the step [-], and the forces after the step (a new dict).
    """
    after = dict(forces)
    change = 0.0
    zero = np.zeros(3)
    for key in set(forces) | set(new_forces):
        old = forces.get(key, zero)
        new = old + alpha * (new_forces.get(key, zero) - old)
        change = max(change, float(np.max(np.abs(new - old))))
        if np.any(new):
            after[key] = new
        else:
            after.pop(key, None)
    scale = max((_norm(f) for f in after.values()), default=0.0)
    # Converged when neither the shape [rad] nor the forces (relative) still move.
    size = max(alpha * float(np.max(np.abs(dq), initial=0.0)), change / max(scale, 1e-12))
    return size, after


@dataclass(frozen=True)
class _Setup:
    """Validated inputs of one call, in the chain's frame."""

    tensions: np.ndarray
    insertion: float
    roll: float
    rotation: np.ndarray  # roll: chain frame to base frame
    exit_arc_length: float  # chain arc length at the introducer's exit [m]
    first_coordinate: int  # first free joint coordinate
    stiffness: np.ndarray  # joint stiffness with the exit's joint stiffened [N*m/rad]
    gravity: np.ndarray | None  # chain frame [m/s^2]
    loads: tuple  # user loads, chain frame and arc lengths
    active: np.ndarray  # indices of the sample points out of the introducer
    user_arrays: tuple  # the user loads as arrays: arc lengths, forces, moments, follower


class _Anchors:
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


class _FreeLength:
    """Validates load arc lengths against the free length (for :func:`check_loads`)."""

    def __init__(self, length: float) -> None:
        self.length = length

    def check_arc_lengths(self, arc_lengths: object, name: str) -> np.ndarray:
        s = np.atleast_1d(np.asarray(arc_lengths, dtype=float))
        bad = (s < 0.0) | (s > self.length * (1 + 1e-9)) | ~np.isfinite(s)
        if np.any(bad):
            raise ParameterError(
                f"{name}: must lie in [0, {self.length:g}] m (from the introducer's exit), "
                f"got {s[bad][0]:g}"
            )
        return np.minimum(s, self.length)
