r"""Model-predictive steering of a tendon-driven catheter: tip position and contact force.

:class:`SteeringMPC` is the facade of a pipeline whose stages each have a module:

- the inputs and their limits (:mod:`observer.control.actuators`);
- the prediction: the PRB statics linearized at the current inputs every step (real-time
  iteration, :mod:`observer.control.prediction`), with the contact force's response when a
  contact is estimated;
- the offset-free feedback: output disturbance and wall motion
  (:mod:`observer.control.feedback`);
- the sparse horizon QP through qpsolvers, warm-started (:mod:`observer.control.horizon_qp`);
- the result (:mod:`observer.control.command`).

Timing convention. A step receives the measurements of one instant; command ``i`` of the
horizon (``i = 0`` is applied now) takes effect ``dt * (i + 1 + delay)`` after it, with
``delay`` the extra steps of latency of the loop (actuators, sensing). Position targets given
as (horizon, 3) rows are read at those times.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from models import Catheter, ConvergenceError, ModelError

from .._checks import flag, integer, number, numbers
from ..estimate import Contact, ContactEstimate, EstimateStatus
from ..exceptions import InputError
from ..measurement import ShapeMeasurement
from .actuators import ActuatorLayout, antagonistic_pairs
from .command import ControlStatus, SteeringCommand
from .contact_filter import ContactSmoothing, ContactTracker, TrackedContact
from .feedback import OutputDisturbance, WallMotion
from .horizon_qp import HorizonQP, QPData
from .nlp_mpc import NLPHorizon
from .prediction import Linearization, PRBPrediction
from .target import TipTarget
from .tension_gains import TensionCalibration, TensionGains, in_command_space

__all__ = ["SteeringMPC", "tip_measurement"]

#: A force target's contact must carry at least this share of the target along its
#: direction to be regulated; below it the tip is still approaching [-].
_CONTACT_SHARE = 0.1
#: A predicted tip error above this at the end of the horizon, with an input on its bound, is
#: reported as out of reach [m].
_REACH_TOLERANCE = 0.2e-3
#: Contacts this share of the length from the tip are tip contacts [-].
_TIP_ZONE = 0.05
#: Body contacts below this force are noise of the estimate, not walls to hold [N].
_BODY_FORCE = 5e-3
#: Slack of the force limit counted as a softened constraint [N].
_SLACK_TOLERANCE = 1e-5
#: Out of reach: no input within its bounds cuts the tip's error by this share of what an
#: input at a bound would [-].
_FREE_SHARE = 0.1
#: A predicted contact force this close to its bound counts as held there [N].
_BOUND_TOLERANCE = 1e-4


def _scatter(contact: Contact) -> float:
    """A contact's force scatter [N]: its track's, 0 for a frame's own contact (no track)."""
    return contact.force_scatter if isinstance(contact, TrackedContact) else 0.0


def tip_measurement(shape: ShapeMeasurement, free_length: float | None = None) -> np.ndarray:
    """The measured tip position of a shape measurement, base frame [m], (3,).

    The EM tip position if measured; otherwise the last tracked point if it lies at the tip
    (within 0.1 mm of ``free_length``; any last point when ``free_length`` is ``None``).

    Raises:
        InputError: If the shape does not observe the tip.
    """
    if shape.tip_position is not None:
        return np.array(shape.tip_position, dtype=float)
    if shape.arc_lengths is not None and shape.positions is not None and len(shape.arc_lengths):
        if free_length is None or abs(float(shape.arc_lengths[-1]) - free_length) <= 1e-4:
            return np.array(shape.positions[-1], dtype=float)
    raise InputError(
        "shape: the controller needs the tip's position: give tip_position, or track a point "
        "at the tip (the last arc length equal to the free length)"
    )


class _Step(NamedTuple):
    """A step's inputs and linearization (:meth:`SteeringMPC._linearized`)."""

    u_meas: np.ndarray  # measured inputs
    y_meas: np.ndarray  # measured tip [m]
    u_last: np.ndarray  # last command
    contact: Contact | None  # the most distal estimated contact used
    measured_force: float | None  # its force along the regulated direction [N]
    lin: Linearization


class SteeringMPC:
    """Model-predictive steering of the tip's position and contact force.

    Args:
        catheter: The catheter as the controller knows it (nominal, zero insertion).
        n_links: Links of the controller's PRB chain.
        horizon: Steps of the prediction, >= 1.
        dt: Control period [s], > 0.
        tension_bounds: (lower, upper) of every tendon's tension [N]; lower >= 0.
        tension_rate: Largest change of a tension [N/s], > 0.
        insertion_bounds: (lower, upper) insertion [m], or ``None``: insertion is not used.
        insertion_rate: Largest insertion speed [m/s], > 0.
        roll_rate: Largest roll speed [rad/s], or ``None``: roll is not used.
        roll_bounds: (lower, upper) roll [rad], or ``None`` for no bounds.
        force_limit: Largest contact force [N], > 0 (``np.inf``: none). Hard in the QP while
            feasible; softened with an exact penalty otherwise (status ``force_limited``).
        force_margin: Force held in reserve below ``force_limit`` [N], in [0, force_limit):
            the plan keeps every predicted contact force below ``force_limit - force_margin``
            (force targets above that are held there), so that a plant force that scatters
            about its estimate (the estimate's error, the plant's response to its noise
            between steps) stays below the limit.
        force_backoff: Standard deviations of each contact's force scatter held in reserve
            as well [-], >= 0 (needs ``contact_smoothing``): the bound of a contact's force
            is ``force_limit - force_margin - force_backoff * force_scatter``, with the
            scatter measured online by its track (:class:`TrackedContact`), so the reserve
            grows where the plant's force moves from frame to frame (a body pressed on a
            wall near its stability limit) and stays small where it does not. 0: none.
        delay: Extra steps of latency between a command and the measurement that shows it.
        qp_solver: qpsolvers backend; ``None`` picks the first installed of
            :data:`observer.control.horizon_qp.DEFAULT_SOLVERS` (fastest first, as
            ``benchmarks/control.py`` measures them: DAQP, then OSQP held warm).
        position_scale: Tip error that costs as much as a full-rate move of every input
            times ``1 / move_weight`` [m].
        force_scale: Force error weighted like a ``position_scale`` tip error [N].
        move_weight: Weight of a full-rate move of one input [-]: a scalar, or one per input
            (tensions, then insertion and roll if used).
        force_response_time: Time constant of the path along which the predicted force is
            asked to reach its target [s], > 0 (robustness to a force response that the model
            gets wrong, e.g. a wall stiffer than assumed).
        co_contraction_weight: Linear cost of the slacker tendon's tension in each antagonistic
            pair [1/N], relative to a ``position_scale`` error; > 0 keeps antagonistic
            tendons from pulling against each other.
        disturbance_gain: Gain of the output-disturbance filter [-], in (0, 1].
        approach_speed: Speed of the tip toward the wall under a force target without a
            contact [m/s], > 0.
        wall_stiffness: Stiffness of the wall the controller assumes [N/m], > 0 (``np.inf``:
            rigid).
        wall_window: Samples of the wall-motion fit [-], >= 5.
        stick: Predict a contact as sticking (held in every direction); ``False`` (default):
            sliding freely along the wall. A tip pressed on a wall by insertion slides: the
            sticking prediction makes the catheter axially rigid (orders of magnitude too stiff).
        accept_poor_fit: Use estimates of status ``poor_fit`` too (the observer's model
            differs from the catheter: its numbers are still the best fit; a controller in
            closed loop meets that routinely). ``ok`` estimates are always used.
        prediction: ``"linear"`` (default): the linearized prediction and the sparse QP;
            ``"nlp"``: the full nonlinear PRB statics in a CasADi NLP solved by IPOPT
            (:class:`observer.control.nlp_mpc.NLPHorizon`; slower, for cross-checks and large
            moves; sliding contacts only, and the most distal contact only: body contacts
            are not in the NLP's prediction, use ``"linear"`` among body contacts).
        nlp_options: IPOPT options for ``prediction="nlp"`` (e.g. ``{"max_iter": 50}``).
        contact_smoothing: Filter the observer's contacts across frames
            (:class:`observer.control.contact_filter.ContactTracker`: each contact a
            low-passed, covariance-weighted track matched by arc length, held through the
            frames that are not used, decaying), or ``None`` (default): each used frame's
            contacts as they are. A body contact that blinks in and out of the prediction,
            or whose estimated force jumps, moves the model's tip by its compliance every
            step; the filter is for loops whose estimates scatter (a ``poor_fit`` model
            among body contacts); it delays a force estimate by about its time constant.
        body_contacts: Predict with the body contacts (every estimated contact but the
            most distal) as loads holding their walls; ``False``: the most distal only (an
            ablation).
        tension_calibration: Linearize about the measured shape: an effective tension gain
            per tendon (an input disturbance) fitted each step to the shape measurement with
            the estimated contacts as loads (:mod:`observer.control.tension_gains`), so that
            the prediction's shape and sensitivities are the plant's; the output
            disturbance removes what is left. ``None`` (default): linearize at the commanded
            inputs. Not with ``prediction="nlp"``.

    Raises:
        InputError: On invalid settings.
    """

    def __init__(  # noqa: PLR0913
        self,
        catheter: Catheter,
        n_links: int = 50,
        horizon: int = 10,
        dt: float = 0.01,
        tension_bounds: tuple[float, float] = (0.0, 5.0),
        tension_rate: float = 20.0,
        insertion_bounds: tuple[float, float] | None = None,
        insertion_rate: float = 0.01,
        roll_rate: float | None = None,
        roll_bounds: tuple[float, float] | None = None,
        force_limit: float = 0.4,
        *,
        delay: int = 0,
        qp_solver: str | None = None,
        position_scale: float = 1e-4,
        force_scale: float = 2e-3,
        move_weight: float | np.ndarray = 1e-3,
        force_response_time: float = 0.03,
        co_contraction_weight: float = 1.0,
        disturbance_gain: float = 0.3,
        approach_speed: float = 2e-3,
        wall_stiffness: float = np.inf,
        wall_window: int = 14,
        accept_poor_fit: bool = True,
        stick: bool = False,
        force_margin: float = 0.0,
        force_backoff: float = 0.0,
        prediction: str = "linear",
        nlp_options: dict | None = None,
        contact_smoothing: ContactSmoothing | None = None,
        body_contacts: bool = True,
        tension_calibration: TensionCalibration | None = None,
    ) -> None:
        if not isinstance(catheter, Catheter):
            raise InputError(f"catheter: expected a models.Catheter, got {type(catheter).__name__}")
        if catheter.n_tendons == 0:
            raise InputError("catheter: a steering controller needs at least one tendon")
        self.catheter = catheter
        self.horizon = integer(horizon, "horizon", 1)
        self.dt = number(dt, "dt", low=0.0, low_open=True, unit="[s]")
        self.delay = integer(delay, "delay", 0)
        self.layout = ActuatorLayout.build(
            catheter.n_tendons,
            tension_bounds,
            tension_rate,
            insertion_bounds,
            insertion_rate,
            roll_rate,
            roll_bounds,
        )
        self.force_limit = number(
            force_limit, "force_limit", low=0.0, low_open=True, finite=False, unit="[N]"
        )
        self.force_margin = number(force_margin, "force_margin", low=0.0, unit="[N]")
        if self.force_margin >= self.force_limit:
            raise InputError(
                f"force_margin: must lie below force_limit ({self.force_limit:g} N), "
                f"got {self.force_margin!r}"
            )
        # [N]: the bound of the plan's forces (less each contact's backoff)
        self.planned_force_limit = self.force_limit - self.force_margin
        self.force_backoff = number(force_backoff, "force_backoff", low=0.0, unit="[-]")
        self.position_scale = number(
            position_scale, "position_scale", low=0.0, low_open=True, unit="[m]"
        )
        self.force_scale = number(force_scale, "force_scale", low=0.0, low_open=True, unit="[N]")
        weights = numbers(move_weight, "move_weight")
        if weights.shape not in ((), (self.layout.size,)):
            raise InputError(
                f"move_weight: expected a scalar or {self.layout.size} values (one per input), "
                f"got shape {weights.shape}"
            )
        if not np.all(np.isfinite(weights)) or np.any(weights <= 0):
            raise InputError(f"move_weight: expected finite values > 0, got {weights.tolist()}")
        self.move_weight = np.broadcast_to(weights, (self.layout.size,)).copy()
        self.force_response_time = number(
            force_response_time, "force_response_time", low=0.0, low_open=True, unit="[s]"
        )
        self.co_contraction_weight = number(co_contraction_weight, "co_contraction_weight", low=0.0)
        gain = number(disturbance_gain, "disturbance_gain", low=0.0, high=1.0, low_open=True)
        self.approach_speed = number(
            approach_speed, "approach_speed", low=0.0, low_open=True, unit="[m/s]"
        )
        self.stick = flag(stick, "stick")
        stiffness = number(
            wall_stiffness, "wall_stiffness", low=0.0, low_open=True, finite=False, unit="[N/m]"
        )
        self.wall_compliance = 0.0 if np.isinf(stiffness) else 1.0 / stiffness
        self._pairs = antagonistic_pairs(catheter)
        self.model = PRBPrediction(catheter, integer(n_links, "n_links", 1), self.layout)
        self.qp = HorizonQP(self.horizon, self.layout.size, qp_solver)
        self.nlp = self._nlp(prediction, nlp_options)
        self._disturbance = OutputDisturbance(gain)
        self._wall = WallMotion(integer(wall_window, "wall_window", 5), self.dt)
        self.accepted_estimates = {EstimateStatus.OK}
        if flag(accept_poor_fit, "accept_poor_fit"):
            self.accepted_estimates.add(EstimateStatus.POOR_FIT)
        if contact_smoothing is not None and not isinstance(contact_smoothing, ContactSmoothing):
            raise InputError(
                "contact_smoothing: expected an observer.control.ContactSmoothing or None, got "
                f"{type(contact_smoothing).__name__}"
            )
        self.contact_tracker = (
            None if contact_smoothing is None else ContactTracker(contact_smoothing, self.dt)
        )
        if self.force_backoff > 0.0 and self.contact_tracker is None:
            raise InputError(
                "force_backoff: the force scatter is measured by the contact filter; give "
                "contact_smoothing=ContactSmoothing() or force_backoff=0"
            )
        self.use_body_contacts = flag(body_contacts, "body_contacts")
        if tension_calibration is not None:
            if not isinstance(tension_calibration, TensionCalibration):
                raise InputError(
                    "tension_calibration: expected an observer.control.TensionCalibration or "
                    f"None, got {type(tension_calibration).__name__}"
                )
            if self.nlp is not None:
                raise InputError(
                    "tension_calibration: the NLP prediction solves at the commanded tensions; "
                    "use prediction='linear'"
                )
        #: The effective tension gains (``None``: the model's tensions are the commanded ones).
        self.tension_gains = (
            None
            if tension_calibration is None
            else TensionGains(catheter.n_tendons, tension_calibration)
        )
        #: The linearization of the last step (``None`` before the first, or if it failed).
        self.last_linearization: Linearization | None = None
        self._last: np.ndarray | None = None
        self._contact_force = np.zeros(3)
        # The force scatter of the regulated contact and of the body contacts [N].
        self._contact_scatter = 0.0
        self._body_scatter = np.zeros(0)
        # Times after the measurement at which each command of the horizon takes effect [s].
        self._times = self.dt * (np.arange(self.horizon) + 1 + self.delay)

    def reset(self) -> None:
        """Forget the streaming state: last command, warm starts, disturbance, wall motion."""
        self._last = None
        self.last_linearization = None
        if self.contact_tracker is not None:
            self.contact_tracker.reset()
        self.model.reset()
        self.qp.reset()
        if self.nlp is not None:
            self.nlp.reset()
        self._disturbance.reset()
        self._wall.reset()
        if self.tension_gains is not None:
            self.tension_gains.reset()
        self._contact_scatter = 0.0
        self._body_scatter = np.zeros(0)

    @property
    def last_command(self) -> np.ndarray | None:
        """The last commanded input vector (:class:`ActuatorLayout` order), or ``None``."""
        return None if self._last is None else self._last.copy()

    # ------------------------------------------------------------------------------ step
    def step(
        self,
        tensions: np.ndarray,
        shape: ShapeMeasurement,
        insertion: float = 0.0,
        roll: float = 0.0,
        target: TipTarget | None = None,
        estimate: ContactEstimate | None = None,
    ) -> SteeringCommand:
        """One control step: linearize at the current inputs, solve the horizon QP.

        Args:
            tensions: Measured proximal tensions, (n_tendons,) [N].
            shape: The shape measurement of this instant (it must observe the tip).
            insertion: Measured insertion [m].
            roll: Measured roll [rad].
            target: What the tip should do (:class:`TipTarget`).
            estimate: The observer's contact estimate of this instant (only ``ok`` estimates
                are used): the contact the prediction respects.

        Returns:
            The command; check ``status``.

        Raises:
            InputError: On invalid inputs.
        """
        start = time.perf_counter()
        step = self._linearized(tensions, shape, insertion, roll, target, estimate, start)
        if isinstance(step, SteeringCommand):
            return step  # the model failed: the last command is held
        assert target is not None  # checked
        u_meas, y_meas, u_last, contact, measured_force, lin = step
        data, status, message = self._qp_data(lin, u_meas, u_last, y_meas, target, measured_force)
        if self.nlp is None:
            solution, failure = self.qp.solve(data), f"QP backend {self.qp.solver!r} failed"
        else:
            solution = self.nlp.solve(data, lin, contact)
            failure = self.nlp.failure
        if solution.inputs is None:
            return self._hold(
                u_last, insertion, roll, y_meas, start, ControlStatus.SOLVER_FAILED, failure
            )
        command = self.layout.clip(solution.inputs[0])
        self._last = command
        if status == ControlStatus.OK:
            status, message = self._judge(solution, data)
        forces = None
        if solution.forces is not None and lin.contact is not None:
            forces = solution.forces[:, None] * lin.contact.direction
        tensions_out, d, phi = self.layout.split(command, insertion, roll)
        return SteeringCommand(
            tensions=tensions_out,
            insertion=d,
            roll=phi,
            predicted_tip_positions=np.asarray(solution.tips),
            predicted_contact_forces=forces,
            status=status,
            solve_time=time.perf_counter() - start,
            qp_time=solution.solve_time,
            message=message,
            force_slack=solution.slack,
            gains_at_bound=() if self.tension_gains is None else self.tension_gains.at_bound,
            inputs_trajectory=solution.inputs,
        )

    # ------------------------------------------------------------------------- internals
    def _nlp(self, prediction: object, options: dict | None) -> NLPHorizon | None:
        """The NLP horizon for ``prediction="nlp"``, ``None`` for the linear one."""
        if prediction == "linear":
            return None
        if prediction != "nlp":
            raise InputError(f"prediction: expected 'linear' or 'nlp', got {prediction!r}")
        if self.stick:
            raise InputError("prediction='nlp' predicts sliding contacts: use stick=False")
        return NLPHorizon(self.model, self.layout, self.horizon, self.wall_compliance, options)

    def _check(self, tensions, shape, insertion, roll, target, estimate):  # noqa: ANN001, ANN202
        n_t = self.catheter.n_tendons
        tension = numbers(tensions, "tensions").reshape(-1)
        if tension.shape != (n_t,):
            raise InputError(
                f"tensions: expected {n_t} values (one per tendon) [N], got {tension.size}"
            )
        if not np.all(np.isfinite(tension)) or np.any(tension < 0):
            raise InputError(f"tensions: expected finite values >= 0 N, got {tension.tolist()}")
        if not isinstance(shape, ShapeMeasurement):
            raise InputError(
                f"shape: expected an observer.ShapeMeasurement, got {type(shape).__name__}"
            )
        d = number(insertion, "insertion", unit="[m]")
        phi = number(roll, "roll", unit="[rad]")
        if not isinstance(target, TipTarget):
            raise InputError(f"target: expected an observer.TipTarget, got {type(target).__name__}")
        target.positions(self.horizon)  # the number of rows
        target.forces(self.horizon)
        if estimate is not None and not isinstance(estimate, ContactEstimate):
            raise InputError(
                "estimate: expected an observer.ContactEstimate or None, got "
                f"{type(estimate).__name__}"
            )
        y = tip_measurement(shape, self.catheter.length + d if self.layout.use_insertion else None)
        return self.layout.stack(tension, d, phi), y

    def frame_contacts(self, estimate: ContactEstimate | None) -> list[Contact] | None:
        """The contacts this step predicts with, from the observer's estimate of the frame.

        Only estimates of an accepted status are used (``ok``, and ``poor_fit`` unless
        ``accept_poor_fit=False``). Without contact smoothing: the used estimate's contacts,
        ``None`` if it is not used. With it: the filtered tracks (held through frames that
        are not used), ``None`` while there are none.
        """
        used = estimate is not None and estimate.status in self.accepted_estimates
        if self.contact_tracker is not None:
            tracked: list[Contact] = list(self.contact_tracker.update(estimate if used else None))
            return tracked or None
        if not used:
            return None
        assert estimate is not None  # used
        return list(estimate.contacts) or None

    def body_contacts(
        self, contacts: list[Contact] | None, regulated: Contact | None
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The step's contacts other than ``regulated``: arc lengths [m], forces [N].

        Every contact the observer reports enters the prediction: the regulated one (the
        most distal) with its force response, the others as loads that hold their walls
        (:class:`observer.control.prediction.BodyConstraint`). Contacts below
        :data:`_BODY_FORCE` carry no direction to hold (noise) and are left out.
        """
        if not self.use_body_contacts or not contacts:
            return None, None
        others = [
            c
            for c in contacts
            if c is not regulated and float(np.linalg.norm(c.force)) > _BODY_FORCE
        ]
        if not others:
            return None, None
        self._body_scatter = np.array([_scatter(c) for c in others])
        return (
            np.array([c.arc_length for c in others]),
            np.array([c.force for c in others], dtype=float),
        )

    def _contact(self, contacts, target: TipTarget, tip: np.ndarray, free_length: float):  # noqa: ANN001, ANN202
        """The contact to predict with, the regulated direction and the measured force along it."""
        if not contacts:
            self._wall.reset()
            return None, None, None
        contact: Contact = max(contacts, key=lambda c: c.arc_length)
        self._contact_force = np.array(contact.force, dtype=float)
        self._contact_scatter = _scatter(contact)
        forces = target.forces(self.horizon)
        if forces is not None:
            direction = forces[0] / np.linalg.norm(forces[0])
            along = float(contact.force @ direction)
            if along < _CONTACT_SHARE * min(float(np.linalg.norm(forces[0])), self.force_limit):
                self._wall.reset()
                return None, None, None
        else:
            norm = float(np.linalg.norm(contact.force))
            if norm <= _BODY_FORCE:  # no direction to hold: noise of the estimate
                self._wall.reset()
                return None, None, None
            direction = contact.force / norm
            along = norm
        # The wall's surface along the direction: the contact point plus the indentation. At
        # the tip the measured tip is the better point (the fit's contact point carries the
        # model's errors; a constant offset, the radius, does not matter for the motion).
        at_tip = contact.arc_length >= free_length - _TIP_ZONE * self.catheter.length
        point = tip if at_tip else contact.position
        indentation = along * self.wall_compliance
        self._wall.update(
            float(point @ direction) + indentation, direction, "tip" if at_tip else "fit"
        )
        return contact, direction, along

    def _linearized(  # noqa: PLR0913
        self,
        tensions: np.ndarray,
        shape: ShapeMeasurement,
        insertion: float,
        roll: float,
        target: TipTarget | None,
        estimate: ContactEstimate | None,
        start: float,
    ) -> SteeringCommand | _Step:
        """A step's checked inputs, its contacts and the model linearized at the last command.

        Shared by this controller and the resolved-rate baseline. Returns the command that
        holds the last one (``model_failed``) if the statics fail at the last command.

        Raises:
            InputError: On invalid inputs.
        """
        u_meas, y_meas = self._check(tensions, shape, insertion, roll, target, estimate)
        assert target is not None  # checked
        u_last = self._last if self._last is not None else self.layout.clip(u_meas)
        free_length = self.catheter.length + (
            float(u_meas[self.layout.insertion]) if self.layout.insertion is not None else 0.0
        )
        contacts = self.frame_contacts(estimate)
        contact, direction, measured_force = self._contact(contacts, target, y_meas, free_length)
        body_arcs, body_forces = self.body_contacts(contacts, contact)
        gains = self.tension_gains
        u_model, sampled = u_last, None
        if gains is not None:
            u_model = u_last.copy()
            u_model[self.layout.tensions] = gains.effective(u_last[self.layout.tensions])
            sampled = gains.sampling(shape, free_length, insertion, roll)
        try:
            lin = self.model.linearize(
                u_model,
                None if contact is None else contact.arc_length,
                None if contact is None else contact.force,
                direction,
                self.wall_compliance,
                self.stick,
                body_arcs,
                body_forces,
                None if sampled is None else sampled[0],
            )
        except (ConvergenceError, ModelError) as error:
            self.last_linearization = None
            return self._hold(
                u_last, insertion, roll, y_meas, start, ControlStatus.MODEL_FAILED, str(error)
            )
        if gains is not None:
            used = gains.value.copy()
            if sampled is not None and lin.samples is not None:
                gains.update(
                    lin.samples,
                    sampled[1],
                    sampled[2],
                    u_meas[self.layout.tensions],
                    u_model[self.layout.tensions],
                )
            lin = in_command_space(lin, used, u_last, self.layout)
        self.last_linearization = lin
        return _Step(u_meas, y_meas, u_last, contact, measured_force, lin)

    def _qp_data(
        self, lin: Linearization, u_meas, u_last, y_meas, target: TipTarget, measured_force
    ):  # noqa: ANN001, ANN202
        layout, N = self.layout, self.horizon
        J = lin.contact_tip_jacobian()
        # Offset-free: the model's tip at the measured inputs against the measured tip.
        disturbance = self._disturbance.update(y_meas, lin.tip + J @ (u_meas - lin.inputs))
        y0 = lin.tip + disturbance
        status, message = ControlStatus.OK, ""
        targets = target.positions(N)
        weight = np.array(target.position_weight) / self.position_scale**2
        force0, gradient = None, np.zeros(layout.size)
        offsets, tip_offsets = np.zeros(N), np.zeros((N, 3))
        force_targets = None
        forces = target.forces(N)
        limit = np.inf
        if lin.contact is not None and measured_force is not None:
            c = lin.contact
            gradient = c.normal_gradient
            force0 = measured_force + gradient @ (lin.inputs - u_meas)
            # The wall's motion is extrapolated under a force target only: a tip steered
            # along a wall (a vessel) moves its contact point, which is no motion of the wall.
            motion = self._wall.displacement(self._times) if forces is not None else np.zeros(N)
            offsets = motion * c.normal_per_wall
            tip_offsets = motion[:, None] * (c.tip_coupling @ c.force_per_wall)
            limit = self._force_bound(c.direction, measured_force, self._contact_force)
            if forces is not None:
                force_targets = forces @ c.direction
                if np.any(force_targets > limit):
                    status = ControlStatus.FORCE_LIMITED
                    backoff = self.planned_force_limit - self.regulated_force_bound
                    message = (
                        f"force target above the limit {limit:.3g} N (force_limit "
                        f"{self.force_limit:g} N less force_margin {self.force_margin:g} N "
                        f"and the backoff {backoff:.3g} N): held at the limit"
                    )
                    force_targets = np.minimum(force_targets, limit)
                # Approach the force target along a first-order path from the estimate: the
                # loop stays stable with the force's response off by a factor of a few.
                blend = np.exp(-self._times / self.force_response_time)
                force_targets = force_targets + blend * (measured_force - force_targets)
        elif forces is not None:
            # No contact yet: approach the wall against the force's direction.
            direction = forces[0] / np.linalg.norm(forces[0])
            targets = y0[None, :] - np.outer(self._times, self.approach_speed * direction)
            weight = np.ones(3) / self.position_scale**2
            status, message = (
                ControlStatus.APPROACHING,
                "no contact estimated: approaching the wall",
            )
        scale = layout.rate * self.dt
        # Against co-contraction: a cost on the slacker tendon of each antagonistic pair (the
        # one whose pull only fights the other), so the pair's common mode goes to its bound.
        tension_cost = np.zeros(layout.size)
        for i, j in self._pairs:
            tension_cost[j if u_last[i] >= u_last[j] else i] = self.co_contraction_weight
        data = QPData(
            u_bar=lin.inputs,
            u_last=u_last,
            scale=scale,
            lower=layout.lower,
            upper=layout.upper,
            y0=y0,
            tip_jacobian=J,
            tip_offsets=tip_offsets,
            targets=targets,
            position_weight=weight,
            force0=force0,
            force_gradient=gradient,
            force_offsets=offsets,
            force_targets=force_targets,
            force_weight=1.0 / self.force_scale**2,
            force_limit=limit,
            move_weight=self.move_weight,
            tension_cost=tension_cost,
            **self._body_limits(lin, u_meas),
        )
        return data, status, message

    def _body_limits(self, lin: Linearization, u_meas: np.ndarray) -> dict[str, np.ndarray]:
        """The body contacts' normal forces at the linearization and their limit (QPData).

        Each body contact's normal is its estimated force's direction, so its normal force
        is the force's norm, bounded by ``force_limit`` like the distal contact's.
        """
        body = lin.body
        if body is None or not np.isfinite(self.force_limit):
            return {}
        measured = np.einsum("ij,ij->i", body.forces, body.normals)
        return {
            "body_forces0": measured + body.gradient @ (lin.inputs - u_meas),
            "body_gradients": body.gradient,
            "body_limits": self._backed_off(self._body_scatter),
        }

    @property
    def regulated_force_bound(self) -> float:
        """The bound of the regulated (most distal) contact's force this step [N].

        The planned limit less its backoff (``force_backoff`` times its track's scatter).
        """
        return float(self._backed_off(self._contact_scatter))

    def _backed_off(self, scatter: np.ndarray | float) -> np.ndarray:
        """The bound of contact forces with these scatters [N].

        The planned limit less ``force_backoff`` scatters, not below zero.
        """
        backoff = self.force_backoff * np.asarray(scatter)
        return np.maximum(self.planned_force_limit - backoff, 0.0)

    def _force_bound(self, direction: np.ndarray, along: float, force: np.ndarray) -> float:
        """The bound on the force along ``direction`` that keeps its norm below the limit.

        The estimate's friction share (tangential over normal force) is assumed to stay.
        """
        tangential = float(np.linalg.norm(force - along * direction))
        share = tangential / along if along > 0 else 0.0
        return self.regulated_force_bound / float(np.sqrt(1.0 + share**2))

    def _judge(self, solution, data: QPData) -> tuple[ControlStatus, str]:  # noqa: ANN001
        if solution.slack > _SLACK_TOLERANCE:
            return ControlStatus.FORCE_LIMITED, (
                f"the force limit could only be kept softened by {solution.slack:.3g} N over "
                "the horizon"
            )
        error = 0.0
        if data.targets is not None:
            error = float(
                np.linalg.norm(
                    (solution.tips[-1] - data.targets[-1])
                    * np.sqrt(data.position_weight)
                    * self.position_scale
                )
            )
        if error > _REACH_TOLERANCE and self._force_bound_reached(solution, data):
            return ControlStatus.FORCE_LIMITED, (
                f"a contact force is at its bound and the tip ends the horizon "
                f"{1e3 * error:.2f} mm from the target: the force limit holds it back"
            )
        reach = data.targets is not None and data.force_targets is None
        if reach and error > _REACH_TOLERANCE and self._saturated(solution, data):
            if self._bounds_block(solution, data):
                return ControlStatus.OUT_OF_REACH, (
                    f"the target is {1e3 * error:.2f} mm beyond what the actuator bounds reach"
                )
        return ControlStatus.OK, ""

    @staticmethod
    def _bounds_block(solution, data: QPData) -> bool:  # noqa: ANN001
        r"""Whether the tip's remaining error is the bounds': only inputs at a bound could cut it.

        The tip cost's gradient per full-rate move of each input at the end of the horizon,
        :math:`\sigma J^T W e`: the error is the bounds' when some input at a bound would cut
        it by moving past the bound (a tendon that would have to push, one at its largest
        tension) and no input within its bounds would cut it by a tenth as much (a slack
        antagonist at 0 N with its agonist free is not out of reach).
        """
        assert solution.inputs is not None and data.targets is not None
        u = solution.inputs[-1]
        e = (solution.tips[-1] - data.targets[-1]) * data.position_weight
        gradient = data.scale * (data.tip_jacobian.T @ e)  # [cost per full-rate move]
        at_low = np.isclose(u, data.lower, atol=1e-6)
        at_high = np.isclose(u, data.upper, atol=1e-6)
        outward = (at_low & (gradient > 0.0)) | (at_high & (gradient < 0.0))
        if not outward.any():
            return False
        free = ~(at_low | at_high)
        largest_free = float(np.max(np.abs(gradient[free]), initial=0.0))
        return largest_free < _FREE_SHARE * float(np.max(np.abs(gradient[outward])))

    @staticmethod
    def _force_bound_reached(solution, data: QPData) -> bool:  # noqa: ANN001
        """Whether a predicted contact force (distal or body) reaches its bound in the plan."""
        if data.limits_distal and solution.forces is not None:
            # The predicted normal forces (the wall's motion in them) against the limit.
            if np.any(np.asarray(solution.forces) >= data.force_limit - _BOUND_TOLERANCE):
                return True
        if len(data.body_limits) and solution.inputs is not None:
            moves = np.asarray(solution.inputs) - data.u_bar  # (N, n_u)
            predicted = data.body_forces0[:, None] + data.body_gradients @ moves.T
            if np.any(predicted >= data.body_limits[:, None] - _BOUND_TOLERANCE):
                return True
        return False

    def _saturated(self, solution, data: QPData) -> bool:  # noqa: ANN001
        """Whether the error remains at the end of the horizon because of the bounds (not rates)."""
        moves = (
            np.abs(np.diff(solution.inputs[-3:], axis=0))
            if len(solution.inputs) >= 3
            else np.zeros(1)
        )
        return bool(np.all(moves < 0.5 * data.scale))

    def _hold(self, u_last, insertion, roll, y, start, status, message):  # noqa: ANN001, ANN202
        tensions, d, phi = self.layout.split(u_last, insertion, roll)
        self._last = u_last
        return SteeringCommand(
            tensions=tensions,
            insertion=d,
            roll=phi,
            predicted_tip_positions=np.tile(y, (self.horizon, 1)),
            predicted_contact_forces=None,
            status=status,
            solve_time=time.perf_counter() - start,
            message=message,
        )
