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
quadratically); the QP decides again when the answer leaves the states, and the states it
finds are solved as equations on the same linearization at once. Slip is counted from where
each contact point was at the previous call (moved with its obstacle), which makes the result
path-dependent, with stick-slip hysteresis. A compliant obstacle's tissue law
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
changes starts from the states extrapolated along it (:mod:`models.predictor`, up to the cubic
through the last four), so a warm step of a ramp or a moving wall usually takes one or two
Newton iterations (with insertion, each state's bending profile is first moved along with the
introducer's exit, :func:`models.simulation_memory.exit_relative`; forces on frictionless walls
are turned onto the normals at the start's points). An iterate whose residual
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

Parts. This module holds the Newton-QP iteration of a call; the result types are in
:mod:`models.simulation_state`, a call's checked inputs in :mod:`models.simulation_setup`, the
candidate contact points in :mod:`models.candidates`, what a state leaves for the next call in
:mod:`models.simulation_memory`, the contact laws of one iteration in
:mod:`models.contact_step`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from ._validation import finite_array, finite_float, positive_float
from ._vectors import norm3 as _norm
from .candidates import CandidateSearch
from .catheter import Catheter
from .configuration import Configuration
from .contact_step import ContactStep
from .environment import Environment
from .exceptions import ConvergenceError, ParameterError
from .loads import PointLoad
from .newton_matrix import NewtonMatrix
from .residual import Problem
from .simulation_memory import (
    Memory,
    StickPoints,
    committed,
    drive_vector,
    predicted_start,
    stick_points,
    unmoved_bounds,
)
from .simulation_setup import CallSetup, call_setup, extended_catheter, to_world
from .simulation_state import SimulatedContact, SimulatedShape, SimulationState
from .statics import JOINT_RANGE, StaticsSolver

__all__ = ["ContactSimulator", "SimulatedContact", "SimulatedShape", "SimulationState"]

#: Largest change of one joint angle in one iteration [rad] (as in the statics).
_MAX_JOINT_STEP = 0.2
#: Converged when the last step moved no joint by more than this [rad] and no contact force
#: by more than this share of the largest.
_STEP_TOLERANCE = 1e-8
#: From this iteration on, a residual that did not halve against the best of the three
#: iterations before it is a stall. Seen in the vessel: the contact set cycling between two
#: states (a sample with a vanishing force joining and leaving; a body contact's whole force
#: hopping between two neighbouring samples, where the equilibrium shares it between them).
#: The rest of the call then takes the QP's steps only
#: (:meth:`models.contact_step.ContactStep.contact_step`), each stalled one at half length:
#: linear convergence instead of a cycle. The accepted state meets the same tolerances.
_CYCLE_START = 8
#: Shifts of the tangent tried when its contact QP is not convex, relative to its largest
#: diagonal entry [-].
_SHIFTS = (0.0, 1e-3, 1e-2, 1e-1)
#: Largest penetration of a rigid wall (or force-gap mismatch) in a converged state [m].
_GAP_TOLERANCE = 1e-9
#: Largest excess of a friction force over mu times its normal force in a converged state [N].
_CONE_TOLERANCE = 1e-9
#: A candidate whose normal force is below this share of the largest is not reported [-].
_FORCE_FLOOR = 1e-9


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
        max_iterations: Newton-QP iterations per call. A call that stalls converges
            linearly from then on (half steps): two sliding contacts two sample points apart
            in the vessel's arch, their friction forces on the cone in opposite directions
            (their slip at rounding level), took 65.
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
        max_iterations: int = 100,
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
        # Each sample's link and distance from the link's origin, for the contact loads.
        self._sample_links = chain.link_index(self._samples)
        self._sample_along = self._samples - np.where(
            self._sample_links >= 0,
            chain.joint_arc_lengths[np.maximum(self._sample_links, 0)],
            0.0,
        )
        self.radius = 0.5 * catheter.outer_diameter
        #: Force that bends the stiffest section by about a radian over the length [N]: the
        #: scale below which a contact force is rounding (1e-12 of it) and against which
        #: complementarity is weighted.
        self.force_scale = max(s.bending_stiffness for s in catheter.sections) / catheter.length**2
        self._contact = ContactStep(
            environment, self.chain, self._samples, self.radius, self.force_scale, self.qp_solver
        )
        self._candidates = CandidateSearch(environment, self.chain, self._samples, self.radius)
        self._memory: Memory | None = None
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

    def _advance(self, setup: CallSetup) -> SimulationState:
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
        obstacles = self.environment.obstacles
        points = to_world(configuration.positions(self._samples), setup)
        anchors = stick_points(points, memory, obstacles, setup.active)
        drive = drive_vector(setup, obstacles)
        predicted = self._predicted(memory, drive, setup)
        # Per obstacle, where each sample was last queried and its gap (models.candidates), kept
        # from the previous calls while the obstacle stays where it was.
        seen = {} if memory is None else unmoved_bounds(memory.seen, memory.poses, obstacles)
        for start in ([predicted] if predicted else []) + [(configuration, forces)]:
            directions: dict = {}  # friction directions, contact states (models.contact_step)
            if memory is not None:
                directions = {"states": dict(memory.states), "sliding": dict(memory.sliding)}
            state, q, new_forces, geometry = self._iterate(
                start[0], dict(start[1]), anchors, directions, setup, seen
            )
            if state.converged:
                self._commit(q, new_forces, geometry, directions, drive, setup)
                assert self._memory is not None
                self._memory.configuration = state.equilibrium.configuration
                # With the obstacles they were queried on (the list may be edited).
                self._memory.seen = {
                    o: (self.environment.obstacles[o], *v) for o, v in seen.items()
                }
                break
            # A prediction that did not converge: again from the previous state itself.
        return state

    def _predicted(self, memory: Memory | None, drive: np.ndarray, setup: CallSetup):  # noqa: ANN202
        """The start extrapolated along the drive (:mod:`models.simulation_memory`)."""
        return predicted_start(
            memory, drive, self.chain, setup.first_coordinate, setup.exit_arc_length
        )

    def _setup(self, tensions, insertion, roll, loads) -> CallSetup:  # noqa: ANN001
        return call_setup(
            self.chain,
            self._samples,
            self.insertion_range,
            self.gravity,
            tensions,
            insertion,
            roll,
            loads,
        )

    def _check_clear(self, configuration: Configuration, setup: CallSetup) -> None:
        if self._memory is not None:
            return  # later calls: obstacles may move into the catheter, contact pushes it out
        s = self._samples[setup.active]
        points = to_world(configuration.positions(s), setup)
        self.environment.check_clear(points, self.radius, where=s - setup.exit_arc_length)

    def _iterate(  # noqa: PLR0913
        self, configuration, forces: dict, anchors: StickPoints, directions: dict, setup, seen: dict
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
        history: list[float] = []
        for iteration in range(self.max_iterations + 1):
            if configuration is None:
                configuration = Configuration(chain, q)
                points = configuration.positions(self._samples[setup.active])
            elif points is None:
                points = configuration.positions(self._samples[setup.active])
            moved = (
                0.0 if previous_points is None else float(np.abs(points - previous_points).max())
            )
            previous_points = points
            reach = max(margin, min(2.0 * moved, 8.0 * margin))
            keys, geometry = self._candidates.candidates(
                points, forces, setup, reach, seen, gradients
            )
            if iteration == 0:
                # The start's forces (extrapolated, or the last state's on an obstacle that may
                # have turned) on frictionless walls along the normals found now.
                forces = self._candidates.frictionless_on_normals(forces, geometry)
            forces = self._candidates.reseated(forces, normals, geometry)
            problem = self._problem(forces, setup)
            maybe_done = last_step <= _STEP_TOLERANCE
            jacobian = configuration.joint_jacobian
            kinematics = (jacobian[3:].T.reshape(chain.n_links, -1, 3), configuration.frames)
            evaluation = self._statics.evaluate(q, problem, tangent=True, kinematics=kinematics)
            residual = evaluation.residual[free:]
            limit = self._statics.tolerance * evaluation.scale + self._statics._floor
            metrics = self._contact.metrics(keys, geometry, forces)
            r_norm = float(np.abs(residual).max(initial=0.0))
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
            alpha = min(1.0, _MAX_JOINT_STEP / max(float(np.abs(dq).max(initial=0.0)), 1e-300))
            history.append(r_norm)
            stalled = len(history) > 1 and r_norm > 0.5 * min(history[-4:-1])
            if iteration >= _CYCLE_START and stalled:
                directions["qp_only"] = True
                alpha *= 0.5
            alpha, configuration, points = self._candidates.penetration_search(
                q, dq, alpha, geometry, points, setup, seen
            )
            q = q.copy()
            q[free:] += alpha * dq
            last_step, forces = _step_size(alpha, dq, forces, new_forces)
            if float(np.abs(q).max(initial=0.0)) > JOINT_RANGE:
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

    def _problem(self, forces: dict, setup: CallSetup) -> Problem:
        """The statics problem with the current contact forces as dead point loads.

        The arrays of :meth:`models.StaticsSolver.point_force_problem` with the user's loads,
        laid out as it does (user loads, contact forces, link weights), built from the call's
        fixed part and the sample points' links (no validation per iterate).
        """
        user = setup.user_arrays
        gravity, user_link, user_along, weights = setup.fixed_loads
        index = [k[0] for k in forces]
        f = np.array([forces[k] for k in forces]).reshape(-1, 3) @ setup.rotation  # R^T f
        none = np.zeros(len(index), dtype=bool)
        zero = np.zeros_like(f)
        arc_lengths = np.concatenate([user[0], self._samples[index]])
        parts = [
            [user[1], f],
            [user[2], zero],
            [user[3], none],
            [user_link, self._sample_links[index]],
            [user_along, self._sample_along[index]],
        ]
        if weights is not None:
            parts[0].append(weights[0])
            parts[1].append(np.zeros((self.chain.n_links, 3)))
            parts[2].append(np.zeros(self.chain.n_links, dtype=bool))
            parts[3].append(weights[1])
            parts[4].append(weights[2])
        forces_all, couples, follower, links, along = (np.concatenate(p) for p in parts)
        problem = Problem(
            setup.tensions,
            setup.loads,
            arc_lengths,
            gravity,
            forces_all,
            couples,
            follower,
            links,
            along,
            self.chain.n_links,
        )
        problem.joint_stiffness = setup.stiffness
        return problem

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
        self,
        q: np.ndarray,
        forces: dict,
        geometry: dict,
        directions: dict,
        drive: np.ndarray,
        setup: CallSetup,
    ) -> None:
        """Keep the state for the next call: shape, forces, stick points, contact states."""
        obstacles = self.environment.obstacles
        self._memory = committed(
            self._memory, q, forces, geometry, directions, drive, obstacles, setup.exit_arc_length
        )


def _step_size(alpha: float, dq: np.ndarray, forces: dict, new_forces: dict) -> tuple:
    """How far a step of length ``alpha`` moves, and the forces after it.

    Returns:
        The larger of the largest joint change [rad] and the largest force change relative to
        the largest force after the step [-], and the forces after the step (a new dict).
    """
    after = dict(forces)
    keys = list(set(forces) | set(new_forces))  # the order of the dict the forces are kept in
    change = 0.0
    if keys:
        zero = np.zeros(3)
        old = np.array([forces.get(key, zero) for key in keys])
        new = old + alpha * (np.array([new_forces.get(key, zero) for key in keys]) - old)
        change = float(np.abs(new - old).max())
        for key, force, loaded in zip(keys, new, new.any(axis=1).tolist(), strict=True):
            if loaded:
                after[key] = force
            else:
                after.pop(key, None)
    scale = max((_norm(f) for f in after.values()), default=0.0)
    # Converged when neither the shape [rad] nor the forces (relative) still move.
    size = max(alpha * float(np.abs(dq).max(initial=0.0)), change / max(scale, 1e-12))
    return size, after
