r"""Offset-free feedback: the output disturbance and the wall's motion, from the measurements.

The model differs from the plant (stiffness, tendon friction, discretization): the difference
between the measured tip and the model's tip at the *measured* inputs is an output
disturbance :math:`d`, filtered to the noise,

.. math::

    \hat d_k = \hat d_{k-1} + \alpha\, (y_k - y_{model}(u_k) - \hat d_{k-1}),

and added to the prediction (offset-free MPC: a constant disturbance is removed exactly at
steady state, whatever its cause). Against a wall, the force prediction is anchored at the
observer's estimate of the force each step (the force disturbance is fed back with gain one),
and the wall's position along the regulated direction, :math:`w = e \cdot p_c + \lambda / k`,
is fitted by a quadratic over a sliding window of the last measurements to extrapolate its
motion over the horizon (a heartbeat moves the wall faster than the actuators' delay allows
to react to).
"""

from __future__ import annotations

import numpy as np

__all__ = ["OutputDisturbance", "WallMotion"]

#: Samples before the wall's motion is extrapolated [-].
_MIN_SAMPLES = 5


class OutputDisturbance:
    r"""First-order filter of the tip's output disturbance.

    Args:
        gain: Filter gain :math:`\alpha` in (0, 1] [-] (1: the last measurement only).
    """

    def __init__(self, gain: float) -> None:
        self.gain = gain
        self.value = np.zeros(3)
        self._started = False

    def reset(self) -> None:
        """Forget the estimate."""
        self.value = np.zeros(3)
        self._started = False

    def update(self, measured: np.ndarray, modelled: np.ndarray) -> np.ndarray:
        r"""Fold one measurement in; returns :math:`\hat d` [m], (3,)."""
        innovation = measured - modelled
        if not self._started:
            self.value = innovation.copy()  # the first measurement, unfiltered
            self._started = True
        else:
            self.value = self.value + self.gain * (innovation - self.value)
        return self.value


class WallMotion:
    """Position of the wall along the regulated direction, and its extrapolation.

    Args:
        window: Samples of the quadratic fit [-], >= 5.
        dt: Sample period [s].
    """

    def __init__(self, window: int, dt: float) -> None:
        self.window = window
        self.dt = dt
        self._samples: list[float] = []
        self._direction: np.ndarray | None = None
        self._source: str | None = None

    def reset(self) -> None:
        """Forget the samples (the contact was lost or the direction changed)."""
        self._samples = []
        self._direction = None
        self._source = None

    def update(self, position: float, direction: np.ndarray, source: str = "") -> None:
        """Add the wall's position along ``direction`` [m] at this step.

        ``source`` names the point it was read from (the measured tip, a fitted contact): the
        samples of another point or direction do not compare, and are dropped.
        """
        if self._direction is not None and float(self._direction @ direction) < 0.999:
            self._samples = []  # another direction: the old positions do not compare
        if source != self._source:
            self._samples = []
        self._source = source
        self._direction = np.array(direction, dtype=float)
        self._samples.append(float(position))
        del self._samples[: -self.window]

    def displacement(self, times: np.ndarray) -> np.ndarray:
        """Predicted motion of the wall from its last sample to ``times`` ahead [s] [m].

        Zero with fewer than five samples (the first ones after a touch carry its
        transient); linear with fewer than the window.
        """
        samples = np.asarray(self._samples)
        if samples.size < _MIN_SAMPLES:
            return np.zeros_like(times)
        t = (np.arange(samples.size) - (samples.size - 1)) * self.dt
        degree = 2 if samples.size >= self.window else 1
        coefficients = np.polyfit(t, samples, degree)
        return np.polyval(coefficients, times) - np.polyval(coefficients, 0.0)
