"""What one controller step returns: the commands, the prediction and a status."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

__all__ = ["ControlStatus", "SteeringCommand"]


class ControlStatus(StrEnum):
    """Outcome of one controller step.

    - ``ok``: the QP solved and the prediction meets every hard constraint.
    - ``out_of_reach``: the position target cannot be reached within the actuator bounds (in
      free space or in contact: only inputs at a bound, a tendon that would have to push or
      one at its largest tension, could cut the tip's remaining error); the command is the
      closest safe one (least-squares tip error).
    - ``force_limited``: the force target exceeds ``force_limit``, or the predicted force
      could only be kept below the limit by softening it (slack above tolerance), or the plan
      holds a contact force (distal or body) at its bound while the tip ends the horizon more
      than 0.2 mm from its position target (the limit holds the tip back); the command is
      the closest safe one.
    - ``approaching``: a force target without an estimated contact: the tip advances toward the
      wall against the target's direction, at the approach speed.
    - ``model_failed``: the controller's statics did not converge at the current inputs; the
      command holds the previous one (no new motion).
    - ``solver_failed``: the QP backend failed; the command holds the previous one.
    """

    OK = "ok"
    OUT_OF_REACH = "out_of_reach"
    FORCE_LIMITED = "force_limited"
    APPROACHING = "approaching"
    MODEL_FAILED = "model_failed"
    SOLVER_FAILED = "solver_failed"


@dataclass
class SteeringCommand:
    """Result of :meth:`observer.SteeringMPC.step`.

    Attributes:
        tensions: Proximal tendon tensions to apply now, (n_tendons,) [N].
        insertion: Insertion to apply now [m] (the measured one if insertion is not used).
        roll: Roll to apply now [rad] (the measured one if roll is not used).
        predicted_tip_positions: Tip positions over the horizon, (horizon, 3) [m] (with the
            disturbance estimate: the prediction of the plant, not of the bare model).
        predicted_contact_forces: Contact force on the tip over the horizon, (horizon, 3) [N],
            or ``None`` without a contact in the prediction.
        status: See :class:`ControlStatus`.
        solve_time: Wall time of the step (linearization and QP) [s].
        qp_time: Wall time of the QP solve alone [s].
        message: Why the status is not ``ok``, if it is not.
        force_slack: Largest softening of the force limit over the horizon [N] (0 when the
            hard constraint held).
        gains_at_bound: Tendons whose effective tension gain (``tension_calibration``) sits
            at its bound: the gains no longer explain the measured shape for them, and the
            output disturbance carries what is left (empty without the gains).
    """

    tensions: np.ndarray
    insertion: float
    roll: float
    predicted_tip_positions: np.ndarray
    predicted_contact_forces: np.ndarray | None
    status: ControlStatus
    solve_time: float = 0.0
    qp_time: float = 0.0
    message: str = ""
    force_slack: float = 0.0
    gains_at_bound: tuple[int, ...] = ()
    inputs_trajectory: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
