r"""Input disturbance: an effective tension gain per tendon, fitted to the measured shape.

The output disturbance (:class:`observer.control.feedback.OutputDisturbance`) removes the
offset between the model's tip and the plant's, but not the error of the sensitivities: a
model linearized at the commanded inputs has the shape the model gives them, and where it
bends differently from the plant (a stiffer plant, tendon channel friction the model does
not know, a tension sensor's scale) its tip answers the inputs along another direction.
Linearizing about the *measured* shape instead takes an input disturbance: the tendon
:math:`j` of the model pulls with the effective tension :math:`g_j T_j`, the gains fitted
each step to the shape measurement with the estimated contacts as loads.

A multiplicative gain is the common form of the differences a model leaves unmodelled in
the tendons: a bending stiffness off by a factor :math:`k` acts on the tendon-driven shape as
the gain :math:`1/k`, channel friction attenuates a tendon's tension by
:math:`e^{-\mu \theta}` (the capstan equation, :math:`\theta` the wrap angle), and
a load cell's scale is a gain. It also scales the sensitivities, :math:`\partial y / \partial T
= g\, \partial y / \partial (gT)`, so the prediction answers the inputs with the plant's gain.

The gains are one common gain :math:`c` of the catheter (a stiffness error and the channels'
friction act on every tendon alike) plus a deviation :math:`\delta_j` per tendon with the prior
:math:`\delta_j \sim N(0, \sigma_\delta^2)`: :math:`g_j = c + \delta_j`. A tendon that hardly
pulls is seen little in the shape, and keeps the catheter's common gain instead of absorbing
what the model leaves unexplained elsewhere.

One damped Gauss-Newton step per control step, from the shape the linearization already
computed (no extra solve of the statics): with :math:`P` the model points' response to the
effective tensions at the linearization :math:`\bar T`, :math:`W` the measurement's whitening
and :math:`\theta = (c, \delta)`,

.. math::

    r = W\,(p_{meas} - \bar p - P (g \circ T - \bar T)), \qquad
    A = W P\, \mathrm{diag}(T)\, \frac{\partial g}{\partial \theta},

    \Delta\theta = (A^T A + I / \sigma^2 + D)^{-1} (A^T r - D \theta), \qquad
    \theta \leftarrow \theta + \alpha\, \Delta\theta,

with :math:`D` the deviations' prior precision :math:`1/\sigma_\delta^2` (zero for :math:`c`),
and :math:`g` clipped to ``bounds``. The damping :math:`\sigma` keeps what the shape does not
determine where it is, and the filter gain :math:`\alpha` smooths the measurement noise over
steps (the iteration continues on the next step, from the new linearization: a real-time
iteration of the fit). What the gains do not explain, the output disturbance still removes
(offset-free MPC).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .._checks import number
from ..exceptions import InputError
from ..measurement import ShapeMeasurement
from .actuators import ActuatorLayout
from .prediction import Linearization, ShapeSamples, ShapeSampling

__all__ = ["TensionCalibration", "TensionGains", "in_command_space"]


@dataclass(frozen=True)
class TensionCalibration:
    """Settings of the effective tension gains (:class:`TensionGains`).

    Attributes:
        filter_gain: Share of a step's Gauss-Newton update taken [-], in (0, 1].
        step_std: Prior standard deviation of a step's update of each gain [-], > 0 (the
            damping: an update the shape does not determine stays near zero).
        deviation_std: Prior standard deviation of a tendon's gain from the common one [-],
            > 0.
        bounds: (lower, upper) of the gains [-], 0 < lower < 1 < upper.
        min_tension: Tendons pulling less than this are not updated [N], >= 0 (their gain
            is not seen in the shape).
    """

    filter_gain: float = 0.3
    step_std: float = 0.1
    deviation_std: float = 0.05
    bounds: tuple[float, float] = (0.3, 2.0)
    min_tension: float = 0.1

    def __post_init__(self) -> None:
        number(self.filter_gain, "filter_gain", low=0.0, high=1.0, low_open=True)
        number(self.step_std, "step_std", low=0.0, low_open=True)
        number(self.deviation_std, "deviation_std", low=0.0, low_open=True)
        number(self.min_tension, "min_tension", low=0.0, unit="[N]")
        try:
            lower, upper = (float(b) for b in self.bounds)
        except (TypeError, ValueError) as error:
            raise InputError(
                f"bounds: expected (lower, upper) gains, got {self.bounds!r}"
            ) from error
        if not (0.0 < lower < 1.0 < upper < np.inf):
            raise InputError(f"bounds: expected 0 < lower < 1 < upper, got {self.bounds!r}")


class TensionGains:
    """The effective tension gain of each tendon, filtered over steps.

    Args:
        n_tendons: Number of tendons.
        settings: :class:`TensionCalibration`.
    """

    def __init__(self, n_tendons: int, settings: TensionCalibration) -> None:
        self.settings = settings
        self.common = 1.0
        self.deviations = np.zeros(n_tendons)

    @property
    def value(self) -> np.ndarray:
        """The gain of each tendon [-], (n_t,)."""
        lower, upper = self.settings.bounds
        return np.clip(self.common + self.deviations, lower, upper)

    @property
    def at_bound(self) -> tuple[int, ...]:
        """The tendons whose gain sits at one of ``bounds`` (the shape asks for more)."""
        lower, upper = self.settings.bounds
        g = self.common + self.deviations
        return tuple(int(i) for i in np.flatnonzero((g <= lower) | (g >= upper)))

    def reset(self) -> None:
        """Back to the model's tensions (every gain 1)."""
        self.common = 1.0
        self.deviations = np.zeros_like(self.deviations)

    def effective(self, tensions: np.ndarray) -> np.ndarray:
        r"""The model's tensions for the actual ``tensions`` [N]: :math:`g \circ T`."""
        return self.value * tensions

    @staticmethod
    def sampling(shape: ShapeMeasurement, free_length: float, insertion: float, roll: float):  # noqa: ANN205
        """The points of ``shape`` to sample the model at, and their values and stds.

        Returns:
            ``(sampling, measured (k, 3) [m], std (k, 3) [m])``, or ``None`` if the shape
            has no position (curvatures only).
        """
        arcs, points, stds = [], [], []
        if shape.arc_lengths is not None and shape.positions is not None:
            arcs.append(np.asarray(shape.arc_lengths, dtype=float))
            points.append(np.asarray(shape.positions, dtype=float))
            stds.append(np.broadcast_to(shape.position_std, points[-1].shape))
        if shape.tip_position is not None:
            arcs.append(np.array([free_length]))
            points.append(np.asarray(shape.tip_position, dtype=float)[None, :])
            std = 1e-4 if shape.tip_position_std is None else shape.tip_position_std
            stds.append(np.broadcast_to(std, (1, 3)))
        if not arcs:
            return None
        sampling = ShapeSampling(np.concatenate(arcs), insertion, roll)
        return sampling, np.concatenate(points), np.concatenate(stds)

    def update(
        self,
        samples: ShapeSamples,
        measured: np.ndarray,
        std: np.ndarray,
        tensions: np.ndarray,
        model_tensions: np.ndarray,
    ) -> np.ndarray:
        """One damped Gauss-Newton step of the gains toward the measured shape.

        Args:
            samples: The model's points at ``model_tensions`` (the linearization), loads held.
            measured: The measured points, base frame [m], (k, 3).
            std: Their noise [m], (k, 3) (``np.inf``: not observed).
            tensions: The measured tensions [N], (n_t,).
            model_tensions: The effective tensions of the linearization [N], (n_t,).

        Returns:
            The gains after the step, (n_t,).
        """
        settings = self.settings
        n_t = len(tensions)
        P = samples.tension_response.reshape(-1, n_t)  # (3k, n_t)
        weight = 1.0 / np.asarray(std, dtype=float).reshape(-1)  # 0 where not observed
        predicted = samples.positions.reshape(-1) + P @ (self.value * tensions - model_tensions)
        r = (np.asarray(measured, dtype=float).reshape(-1) - predicted) * weight
        active = tensions > settings.min_tension
        if not np.any(active) or not np.all(np.isfinite(r)):
            return self.value
        A = P[:, active] * (weight[:, None] * tensions[active])
        B = np.column_stack([A.sum(axis=1), A])  # per (common, deviations of the active)
        prior = np.concatenate([[0.0], np.full(A.shape[1], 1.0 / settings.deviation_std**2)])
        theta = np.concatenate([[self.common], self.deviations[active]])
        normal = B.T @ B + np.diag(1.0 / settings.step_std**2 + prior)
        step = np.linalg.solve(normal, B.T @ r - prior * theta)
        lower, upper = settings.bounds
        self.common = float(np.clip(self.common + settings.filter_gain * step[0], lower, upper))
        self.deviations[active] += settings.filter_gain * step[1:]
        return self.value


def in_command_space(
    lin: Linearization, gains: np.ndarray, inputs: np.ndarray, layout: ActuatorLayout
) -> Linearization:
    """A linearization taken at the effective tensions, as a function of the commands.

    The model was linearized at the effective inputs (tensions ``gains * T``); per newton
    of the commanded tension every response is ``gains`` times the model's.

    Args:
        lin: The linearization at the effective inputs.
        gains: The gains it was taken with, (n_t,).
        inputs: The commanded inputs it stands for (:class:`ActuatorLayout` order).
        layout: The inputs' layout.
    """
    scale = np.ones(layout.size)
    scale[layout.tensions] = gains
    contact = lin.contact
    if contact is not None:
        contact = replace(contact, force_jacobian=contact.force_jacobian * scale)
    body = lin.body
    if body is not None:
        body = replace(body, gradient=body.gradient * scale)
    return replace(
        lin,
        inputs=np.array(inputs, dtype=float),
        tip_jacobian=lin.tip_jacobian * scale,
        contact=contact,
        body=body,
    )
