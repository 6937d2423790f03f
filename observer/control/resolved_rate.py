r"""Baseline: a resolved-rate (Jacobian) controller with the same model and feedback.

Each step takes the same linearization as :class:`observer.SteeringMPC` (the PRB statics at
the last command) and moves the inputs by the damped least-squares step toward the target

.. math::

    \delta u = J^T (J J^T + \mu^2 I)^{-1} K (r - y), \qquad
    \delta\lambda\text{-step: } \delta u = -\frac{g\, c}{g^T g} k_f (\lambda^* - \hat\lambda),

clipped to the rate limits and bounds (tensions additionally relaxed toward their lower
bound by the common mode of antagonistic pairs, so that it does not co-contract either). It
has no horizon, no constraint on the force other than clipping the force target, and no
prediction of the wall's motion: the classical scheme the MPC must beat.
"""

from __future__ import annotations

import time

import numpy as np

from models import Catheter

from .._checks import integer, number
from ..estimate import ContactEstimate
from ..measurement import ShapeMeasurement
from .actuators import ActuatorLayout, antagonistic_pairs
from .command import ControlStatus, SteeringCommand
from .contact_filter import ContactSmoothing
from .mpc import SteeringMPC
from .target import TipTarget
from .tension_gains import TensionCalibration

__all__ = ["ResolvedRateController"]


class ResolvedRateController:
    """Jacobian (resolved-rate) steering with damped least squares.

    Args:
        catheter, n_links, horizon, dt, tension_bounds, tension_rate, insertion_bounds,
            insertion_rate, roll_rate, force_limit, delay, contact_smoothing, body_contacts,
            tension_calibration, force_margin, force_backoff: As :class:`observer.SteeringMPC`
            (``horizon`` only sets how many target rows are read).
        gain: Share of the position error corrected per step [-], in (0, 1].
        force_gain: Share of the force error corrected per step [-], in (0, 1].
        damping: Damping of the least squares [m/unit input].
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
        force_limit: float = 0.4,
        *,
        delay: int = 0,
        gain: float = 0.5,
        force_gain: float = 0.3,
        damping: float = 1e-4,
        approach_speed: float = 2e-3,
        wall_stiffness: float = np.inf,
        contact_smoothing: ContactSmoothing | None = None,
        body_contacts: bool = True,
        tension_calibration: TensionCalibration | None = None,
        force_margin: float = 0.0,
        force_backoff: float = 0.0,
    ) -> None:
        # The input checks, the model and the contact selection are the MPC's.
        self._mpc = SteeringMPC(
            catheter,
            n_links,
            horizon,
            dt,
            tension_bounds,
            tension_rate,
            insertion_bounds,
            insertion_rate,
            roll_rate,
            None,
            force_limit,
            delay=delay,
            approach_speed=approach_speed,
            wall_stiffness=wall_stiffness,
            disturbance_gain=1.0,
            contact_smoothing=contact_smoothing,
            body_contacts=body_contacts,
            tension_calibration=tension_calibration,
            force_margin=force_margin,
            force_backoff=force_backoff,
        )
        self.horizon = integer(horizon, "horizon", 1)
        self.dt = self._mpc.dt
        self.layout: ActuatorLayout = self._mpc.layout
        self.gain = number(gain, "gain", low=0.0, high=1.0, low_open=True)
        self.force_gain = number(force_gain, "force_gain", low=0.0, high=1.0, low_open=True)
        self.damping = number(damping, "damping", low=0.0)
        self._pairs = antagonistic_pairs(catheter)

    def reset(self) -> None:
        """Forget the last command and the model's warm start."""
        self._mpc.reset()

    def step(
        self,
        tensions: np.ndarray,
        shape: ShapeMeasurement,
        insertion: float = 0.0,
        roll: float = 0.0,
        target: TipTarget | None = None,
        estimate: ContactEstimate | None = None,
    ) -> SteeringCommand:
        """One step (arguments as :meth:`observer.SteeringMPC.step`)."""
        start = time.perf_counter()
        mpc, layout = self._mpc, self.layout
        prepared = mpc._linearized(  # noqa: SLF001
            tensions, shape, insertion, roll, target, estimate, start
        )
        if isinstance(prepared, SteeringCommand):
            return prepared  # the model failed: the last command is held
        assert target is not None
        _, y, u_last, _, measured, lin = prepared
        status = ControlStatus.OK
        move = np.zeros(layout.size)
        forces = target.forces(self.horizon)
        if lin.contact is not None and forces is not None and measured is not None:
            c = lin.contact
            wanted = min(float(forces[0] @ c.direction), mpc.regulated_force_bound)
            g = c.normal_gradient
            move = g * self.force_gain * (wanted - measured) / max(float(g @ g), 1e-18)
        else:
            J = lin.contact_tip_jacobian()
            positions = target.positions(self.horizon)
            if positions is None and forces is not None:
                e = forces[0] / np.linalg.norm(forces[0])
                goal = y - self.dt * (1 + mpc.delay) * mpc.approach_speed * e
                status = ControlStatus.APPROACHING
            else:
                assert positions is not None
                goal = positions[0]
            miss = (goal - y) * np.asarray(target.position_weight)
            scale = layout.rate * self.dt  # input units per step: conditions the damping
            Js = J * scale
            A = Js @ Js.T + (self.damping**2) * np.eye(3)
            move = scale * (Js.T @ np.linalg.solve(A, self.gain * miss))
        # No co-contraction: relax the common mode of each antagonistic pair (no tip motion).
        for i, j in self._pairs:
            common = min(u_last[i] + move[i], u_last[j] + move[j]) - layout.lower[i]
            move[[i, j]] -= max(common, 0.0)
        step = np.clip(move, -layout.rate * self.dt, layout.rate * self.dt)
        command = layout.clip(u_last + step)
        mpc._last = command  # noqa: SLF001
        tensions_out, d, phi = layout.split(command, insertion, roll)
        return SteeringCommand(
            tensions=tensions_out,
            insertion=d,
            roll=phi,
            predicted_tip_positions=np.tile(
                lin.tip + lin.tip_jacobian @ (command - lin.inputs), (self.horizon, 1)
            ),
            predicted_contact_forces=None,
            status=status,
            solve_time=time.perf_counter() - start,
            gains_at_bound=() if mpc.tension_gains is None else mpc.tension_gains.at_bound,
        )
