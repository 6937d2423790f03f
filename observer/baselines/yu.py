r"""Yu et al.: dynamic Gaussian mixture kinematics and closed-loop insertion / pitch / roll.

Yu, Wang, Wang et al., "Probabilistic kinematic model of a robotic catheter for 3D position
control". The catheter's kinematics are learned as a dynamic Gaussian mixture model (DGMM)
built and updated online from observations (Alg. 1): the first :math:`N_k` observations become
Gaussians of covariance :math:`\delta^2 I`; each later one moves the nearest mean by the
learning rate. Forward and inverse kinematics are Gaussian mixture regression (Eq. 9-12):

.. math::

    m_i(z) = \mu_i^Y + \Sigma_i^{YZ} (\Sigma_i^{ZZ})^{-1} (z - \mu_i^Z), \qquad
    E[Y | Z = z] = \sum_i \pi_i(z)\, m_i(z), \qquad
    \pi_i(z) = \frac{\omega_i \mathcal N(z; \mu_i^Z, \Sigma_i^{ZZ})}
                    {\sum_k \omega_k \mathcal N(z; \mu_k^Z, \Sigma_k^{ZZ})}

The controller (Sec. 4.2-4.3) splits the steering: the roll turns the bending plane to the
target's azimuth about the insertion axis, the pitch model gives the pull-wire action for the
target's distance from that axis (:math:`E[\delta_d | P_{ref}]`), and the translation model the
insertion for the remaining axial offset (Eq. 18); each action runs in a PI loop on the
measured tip.

On this library's plant. The actuators of :class:`models.ContactSimulator` are the pull-wire
tension (the paper's handle displacement :math:`\delta_d`), the insertion and the roll; the
"measured shape" is the tip position (the paper tracks markers; its state vector's B-spline
shape parameters are not needed by its open-space controller). :func:`yu_training_data` runs
the paper's pitch-stretch procedures (30 procedures of 74 steps, Sec. 4.3) and insertion sweeps
on the simulator in free space, with 0.1 mm tracking noise.

Choices the paper leaves open, and what this implementation does:

- Alg. 1's update reads :math:`\mu + L_r (\mu - x)`, which moves the mean away from the
  observation; it is implemented as :math:`\mu + L_r (x - \mu)` (k-means). :math:`L_r` = 0.05,
  :math:`N_k` = 556 (the paper's count for its pitch model), :math:`\delta` = 0.03 of each
  feature's spread (features are scaled by their training spread), equal weights
  :math:`\omega_i`. With isotropic Gaussians :math:`\Sigma^{YZ} = 0` and Eq. 9 reduces to
  :math:`m_i = \mu_i^Y`; the code keeps the general form.
- The PI loop acts on the set-point handed to the inverse model (radius, axial position and
  azimuth of the target plus the PI correction of the measured error), gains
  :math:`k_p = 0.5`, :math:`k_i = 10\ s^{-1}` at 100 Hz.
- Every observation the controller sees updates the pitch model online (Alg. 1).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from models import Catheter, ContactSimulator

from ..exceptions import InputError
from ._checks import MethodLimitError, array, positive, scalar

__all__ = ["DynamicGMM", "YuCommand", "YuController", "YuTrainingData", "yu_training_data"]


class DynamicGMM:
    r"""Gaussian mixture built and updated online (Yu et al. Alg. 1), with GMR (Eq. 9-12).

    Args:
        scales: Spread of each feature, (D,) [feature units]: features are divided by it.
        n_components: :math:`N_k`, the number of Gaussians.
        covariance: :math:`\delta^2`, each Gaussian's covariance in scaled units [-].
        learning_rate: :math:`L_r` [-].
    """

    def __init__(
        self,
        scales: object,
        n_components: int = 556,
        covariance: float = 0.03**2,
        learning_rate: float = 0.05,
    ) -> None:
        self.scales = array(scales, "scales", [None])
        if self.scales.size < 2 or np.any(self.scales <= 0.0):
            raise InputError("scales: expected at least 2 positive feature spreads")
        if isinstance(n_components, bool) or not isinstance(n_components, int) or n_components < 1:
            raise InputError(f"n_components: expected an integer >= 1, got {n_components!r}")
        self.n_components = n_components
        self.covariance = positive(covariance, "covariance")
        self.learning_rate = scalar(learning_rate, "learning_rate", low=0.0, high=1.0)
        self._means = np.empty((0, self.scales.size))  # scaled

    @property
    def dimension(self) -> int:
        """Feature count D."""
        return self.scales.size

    @property
    def means(self) -> np.ndarray:
        """Means of the Gaussians in feature units, (K, D)."""
        return self._means * self.scales

    def update(self, x: object) -> None:
        """Assimilate one observation (D,) (Alg. 1)."""
        z = array(x, "x", [self.dimension]) / self.scales
        if len(self._means) < self.n_components:
            self._means = np.vstack([self._means, z])
            return
        nearest = int(np.argmin(np.sum((self._means - z) ** 2, axis=1)))
        self._means[nearest] += self.learning_rate * (z - self._means[nearest])

    def fit(self, samples: object) -> DynamicGMM:
        """Assimilate observations (N, D) in order; returns self."""
        for x in array(samples, "samples", [None, self.dimension]):
            self.update(x)
        return self

    def regress(self, z: object, given: tuple[int, ...], wanted: tuple[int, ...]) -> np.ndarray:
        """GMR (Eq. 9-12): :math:`E[x_{wanted} | x_{given} = z]` in feature units.

        Args:
            z: Values of the given features, (len(given),).
            given: Indices of the conditioning features.
            wanted: Indices of the regressed features.
        """
        if len(self._means) == 0:
            raise InputError("DynamicGMM: no observations yet (call fit or update)")
        given, wanted = tuple(given), tuple(wanted)
        if set(given) & set(wanted) or not set(given + wanted) <= set(range(self.dimension)):
            raise InputError(f"regress: bad feature indices given={given} wanted={wanted}")
        value = array(z, "z", [len(given)]) / self.scales[list(given)]
        mu_z = self._means[:, list(given)]
        mu_y = self._means[:, list(wanted)]
        # Isotropic Gaussians: Sigma^ZZ = delta^2 I, Sigma^YZ = 0 (Eq. 9 -> m_i = mu_i^Y).
        sigma_yz = np.zeros((len(wanted), len(given)))
        m = mu_y + (value - mu_z) @ (sigma_yz / self.covariance).T  # Eq. 9
        log_w = -0.5 * np.sum((value - mu_z) ** 2, axis=1) / self.covariance  # Eq. 12
        w = np.exp(log_w - log_w.max())
        return (w / w.sum()) @ m * self.scales[list(wanted)]  # Eq. 11


@dataclass(frozen=True)
class YuTrainingData:
    """Observations for the two models.

    Attributes:
        pitch: (tension [N], tip distance from the base axis [m], tip axial position [m])
            from the pitch-stretch procedures at zero insertion, (N, 3).
        translation: (insertion [m], axial tip displacement [m]) from the sweeps, (M, 2).
    """

    pitch: np.ndarray
    translation: np.ndarray


def _cylindrical(point: np.ndarray) -> tuple[float, float, float]:
    """(distance from the base axis [m], azimuth [rad], axial position [m])."""
    return float(np.hypot(point[0], point[1])), float(np.arctan2(point[1], point[0])), point[2]


def yu_training_data(
    catheter: Catheter,
    rng: np.random.Generator,
    *,
    max_tension: float,
    insertion_range: tuple[float, float] = (-0.02, 0.03),
    procedures: int = 30,
    steps: int = 74,
    tracking_std: float = 1e-4,
    n_links: int = 30,
) -> YuTrainingData:
    """Pitch-stretch procedures and insertion sweeps on the simulator in free space.

    Args:
        catheter: A catheter with one pull wire.
        rng: Random generator (tracking noise): the seed reproduces the data.
        max_tension: Pull-wire tension at full pitch [N].
        insertion_range: Insertion range of the sweeps [m].
        procedures: Pitch-stretch procedures (the paper: 30).
        steps: Steps per procedure, half pulling and half releasing (the paper: 74).
        tracking_std: Tip tracking noise per coordinate [m].
        n_links: Links of the simulator's chain.
    """
    if not isinstance(catheter, Catheter) or catheter.n_tendons != 1:
        raise MethodLimitError("yu_training_data: Yu et al.'s catheter has one pull wire")
    top = positive(max_tension, "max_tension")
    noise = scalar(tracking_std, "tracking_std", low=0.0)
    simulator = ContactSimulator(catheter, [], n_links=n_links, insertion_range=insertion_range)
    half = steps // 2
    profile = top * np.concatenate([np.linspace(0, 1, half), np.linspace(1, 0, steps - half)])
    pitch = []
    for _ in range(procedures):
        for tension in profile:
            tip = simulator.solve([tension], 0.0, 0.0).equilibrium.tip_position
            radius, _, axial = _cylindrical(tip + rng.normal(scale=noise, size=3))
            pitch.append((tension, radius, axial))
    translation = []
    low, high = insertion_range
    for tension in np.linspace(0.0, top, 6):
        base = simulator.solve([tension], 0.0, 0.0).equilibrium.tip_position[2]
        for insertion in np.linspace(low, high, 21):
            tip = simulator.solve([tension], insertion, 0.0).equilibrium.tip_position
            translation.append((insertion, tip[2] - base + rng.normal(scale=noise)))
    return YuTrainingData(np.array(pitch), np.array(translation))


class YuCommand(NamedTuple):
    """Actuator command: unpacks as ``tensions, insertion, roll``.

    Attributes:
        tensions: Pull-wire tension, (1,) [N].
        insertion: Insertion [m].
        roll: Roll about the base axis [rad].
    """

    tensions: np.ndarray
    insertion: float
    roll: float


class YuController:
    """Yu et al.'s closed-loop insertion / pitch / roll control on DGMM kinematics.

    Args:
        catheter: A catheter with one pull wire.
        data: Training observations (:func:`yu_training_data`).
        period: Control period [s] (100 Hz by default).
        gains: PI gains (k_p [-], k_i [1/s]).
        insertion_range: Insertion limits [m]; tension limits are those of the training.

    Example:
        >>> controller = YuController(catheter, yu_training_data(catheter, rng, max_tension=8))
        >>> tensions, insertion, roll = controller.step(tip_measured, target)  # doctest: +SKIP
    """

    def __init__(
        self,
        catheter: Catheter,
        data: YuTrainingData,
        *,
        period: float = 0.01,
        gains: tuple[float, float] = (0.5, 10.0),
        insertion_range: tuple[float, float] = (-0.02, 0.03),
    ) -> None:
        if not isinstance(catheter, Catheter) or catheter.n_tendons != 1:
            raise MethodLimitError("YuController: Yu et al.'s catheter has one pull wire")
        if not isinstance(data, YuTrainingData):
            raise InputError(f"data: expected YuTrainingData, got {type(data).__name__}")
        self.catheter = catheter
        self.period = positive(period, "period")
        self.kp = scalar(gains[0], "gains[0]", low=0.0)
        self.ki = scalar(gains[1], "gains[1]", low=0.0)
        self.insertion_range = (float(insertion_range[0]), float(insertion_range[1]))
        self.bend_angle = catheter.tendons[0].angle  # bending direction at zero roll [rad]
        pitch = array(data.pitch, "data.pitch", [None, 3])
        translation = array(data.translation, "data.translation", [None, 2])
        self.max_tension = float(pitch[:, 0].max())
        self.pitch_model = DynamicGMM(np.ptp(pitch, axis=0) + 1e-12).fit(pitch)
        self.translation_model = DynamicGMM(np.ptp(translation, axis=0) + 1e-12, 200)
        self.translation_model.fit(translation)
        self.reset()

    def reset(self) -> None:
        """Zero the PI integrators and forget the last command."""
        self._integral = np.zeros(3)  # radius [m*s], azimuth [rad*s], axial [m*s]
        self._last: YuCommand | None = None
        self.step_time = 0.0

    def _inverse(self, radius: float, axial: float, azimuth: float) -> YuCommand:
        """Actions for a set-point in cylindrical coordinates (Sec. 4.2, Eq. 18)."""
        tension = float(self.pitch_model.regress([radius], (1,), (0,))[0])
        tension = min(max(tension, 0.0), self.max_tension)
        reached = float(self.pitch_model.regress([tension], (0,), (2,))[0])
        insertion = float(self.translation_model.regress([axial - reached], (1,), (0,))[0])
        insertion = min(max(insertion, self.insertion_range[0]), self.insertion_range[1])
        roll = azimuth - self.bend_angle
        if self._last is not None:  # the roll driver turns the short way
            roll = self._last.roll + float(np.angle(np.exp(1j * (roll - self._last.roll))))
        return YuCommand(np.array([tension]), insertion, roll)

    def step(self, tip_measured: object, target: object) -> YuCommand:
        """One control period: PI on the measured tip error, inverse DGMM, online update.

        Args:
            tip_measured: Measured tip position in the base frame (3,) [m].
            target: Desired tip position in the base frame (3,) [m].

        Returns:
            The command to apply now.
        """
        start = time.perf_counter()
        measured = _cylindrical(array(tip_measured, "tip_measured", [3]))
        wanted = _cylindrical(array(target, "target", [3]))
        if self._last is not None:  # Alg. 1: the observation of the last command
            self.pitch_model.update(
                [self._last.tensions[0], measured[0], measured[2] - self._last.insertion]
            )
        error = np.array(
            [
                wanted[0] - measured[0],
                float(np.angle(np.exp(1j * (wanted[1] - measured[1])))),
                wanted[2] - measured[2],
            ]
        )
        self._integral += error * self.period
        correction = self.kp * error + self.ki * self._integral
        command = self._inverse(
            wanted[0] + correction[0], wanted[2] + correction[2], wanted[1] + correction[1]
        )
        self._last = command
        self.step_time = time.perf_counter() - start
        return command
