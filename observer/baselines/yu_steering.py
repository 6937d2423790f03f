"""Yu et al.'s controller behind the steering interface, for closed-loop comparisons.

:class:`YuSteering` wraps :class:`observer.baselines.YuController` so that the closed-loop
harness of :mod:`observer.control` (and ``benchmarks/control.py``, ``benchmarks/compare.py``)
can drive it like an :class:`observer.SteeringMPC`: the same ``step(tensions, shape, insertion,
roll, target, estimate)`` call, a :class:`observer.control.SteeringCommand` back. The paper's
controller reads the measured tip only: the tensions, the rest of the shape and any contact
estimate are ignored, and its "prediction" is the target held over the horizon.
"""

from __future__ import annotations

import time

import numpy as np

from models import Catheter

from ..control import ControlStatus, SteeringCommand, TipTarget, tip_measurement
from ..control.actuators import ActuatorLayout
from ..exceptions import InputError
from ..measurement import ShapeMeasurement
from .yu import YuController, yu_training_data

__all__ = ["YuSteering"]

#: Its rates are not limited (the paper's PI loop has no rate constraints): a bound this large
#: makes the layout's rate checks trivially true.
_UNBOUNDED = 1e9


class YuSteering:
    """Yu et al.'s Gaussian-mixture controller with the steering controllers' interface.

    Its kinematics are learned from the catheter it will steer (the paper's pitch-stretch and
    insertion procedures, run on ``catheter`` as the paper runs them on its robot).

    Args:
        catheter: The catheter the controller learns on and steers (one pull wire).
        dt: Control period [s], > 0.
        insertion_range: (low, high) insertion bounds [m].
        horizon: Rows of the (constant) predicted tip path it reports, >= 1.
        max_tension: Largest pull-wire tension of the training procedures and commands [N].
        seed: Seed of the training data's generator.

    Raises:
        InputError: On invalid arguments (see :class:`observer.baselines.YuController`).
    """

    def __init__(
        self,
        catheter: Catheter,
        dt: float,
        insertion_range: tuple[float, float],
        horizon: int = 10,
        max_tension: float = 8.0,
        seed: int = 3,
    ) -> None:
        data = yu_training_data(catheter, np.random.default_rng(seed), max_tension=max_tension)
        low, high = insertion_range
        self.yu = YuController(catheter, data, period=dt, insertion_range=(low, high))
        if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
            raise InputError(f"horizon: expected an integer >= 1, got {horizon!r}")
        self.horizon = int(horizon)
        self.layout = ActuatorLayout.build(
            1, (0.0, max_tension), _UNBOUNDED, (low, high), _UNBOUNDED, _UNBOUNDED, None
        )

    def reset(self) -> None:
        """Forget the loop's state (integrators, online mixture updates stay learned)."""
        self.yu.reset()

    def step(  # noqa: PLR0913
        self,
        tensions: object,
        shape: ShapeMeasurement,
        insertion: float = 0.0,
        roll: float = 0.0,
        target: TipTarget | None = None,
        estimate: object = None,
    ) -> SteeringCommand:
        """One control period toward the first row of ``target`` from the measured tip.

        Raises:
            InputError: If ``target`` is missing or has no position, or the shape does not
                observe the tip.
        """
        del tensions, insertion, roll, estimate  # the paper's loop reads the tip only
        rows = None if target is None else target.positions(self.horizon)
        if rows is None:
            raise InputError("target: Yu et al.'s controller needs a TipTarget(position=...)")
        start = time.perf_counter()
        goal = np.array(rows[0])
        command = self.yu.step(tip_measurement(shape), goal)
        return SteeringCommand(
            tensions=np.asarray(command.tensions, dtype=float),
            insertion=float(command.insertion),
            roll=float(command.roll),
            predicted_tip_positions=np.tile(goal, (self.horizon, 1)),
            predicted_contact_forces=None,
            status=ControlStatus.OK,
            solve_time=time.perf_counter() - start,
        )
