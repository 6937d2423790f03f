"""Simulated shape and tension sensors: noisy readings of a shape, or of a simulated state.

Each ``read_*`` function reads the true value from a shape (any object with ``positions``,
``curvatures``, ``tip_position`` and ``tip_rotation``, :class:`Shape`: a
:class:`models.Configuration`, a :class:`models.Equilibrium` or the
:class:`models.SimulatedShape` of a contact simulation) and adds zero-mean Gaussian noise of the
given standard deviation, drawn from the caller's generator so that runs are reproducible.

:func:`read_state` reads everything a contact observer takes from one
:class:`models.SimulationState` at once, as a :class:`SensorReadings` of plain arrays whose
:meth:`SensorReadings.shape_measurement` is the keyword arguments of the observer's shape
measurement. Sensors fixed in the catheter's material (FBG gratings, markers) move out of the
introducer with the insertion: :func:`material_arc_lengths` says where they are.

Example:
    >>> import numpy as np
    >>> from models import scenarios, sensors
    >>> scenario = scenarios.press_wall(steps=2)
    >>> _, state = next(scenario.run())
    >>> readings = sensors.read_state(
    ...     state, np.linspace(0.005, 0.04, 8), np.linspace(0.0025, 0.0375, 8),
    ...     rng=np.random.default_rng(0))
    >>> readings.positions.shape
    (8, 3)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ._validation import finite_array, finite_float, nonnegative_float
from .exceptions import ParameterError

__all__ = [
    "SensorReadings",
    "Shape",
    "material_arc_lengths",
    "read_curvatures",
    "read_positions",
    "read_state",
    "read_tensions",
    "read_tip_pose",
]


class Shape(Protocol):
    """What the sensors read: a backbone queried at arc lengths, and its tip pose."""

    def positions(self, arc_lengths: object) -> np.ndarray:
        """Backbone positions in the base frame, (N, 3) [m]."""
        ...

    def curvatures(self, arc_lengths: object) -> np.ndarray:
        """Body-frame curvatures (u1, u2, twist), (N, 3) [1/m]."""
        ...

    @property
    def tip_position(self) -> np.ndarray:
        """Tip position in the base frame, (3,) [m]."""
        ...

    @property
    def tip_rotation(self) -> np.ndarray:
        """Tip rotation, tip frame to base frame, (3, 3)."""
        ...


def _generator(rng: object) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ParameterError(
            f"rng: expected a numpy.random.Generator (np.random.default_rng(seed)), got "
            f"{type(rng).__name__}"
        )
    return rng


def read_positions(
    configuration: Shape, arc_lengths: np.ndarray, std: float, rng: np.random.Generator
) -> np.ndarray:
    """Tracked backbone points (markers, EM coils, a shape-sensing fiber), (N, 3) [m].

    Args:
        configuration: The true shape.
        arc_lengths: Where the points sit [m].
        std: Noise per coordinate [m].
        rng: Random generator.
    """
    std = nonnegative_float(std, "std")
    truth = configuration.positions(arc_lengths)
    return truth + _generator(rng).normal(scale=std, size=truth.shape)


def read_curvatures(
    configuration: Shape, arc_lengths: np.ndarray, std: float, rng: np.random.Generator
) -> np.ndarray:
    """Fiber-Bragg-grating bending curvatures (u1, u2) in the body frame, (M, 2) [1/m]."""
    std = nonnegative_float(std, "std")
    truth = configuration.curvatures(arc_lengths)[:, :2]
    return truth + _generator(rng).normal(scale=std, size=truth.shape)


def read_tip_pose(
    configuration: Shape,
    position_std: float,
    rotation_std: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Electromagnetic tracker at the tip: position (3,) [m] and rotation (3, 3).

    The rotation noise is a random rotation vector of ``rotation_std`` [rad] per axis, applied
    in the base frame.
    """
    position_std = nonnegative_float(position_std, "position_std")
    rotation_std = nonnegative_float(rotation_std, "rotation_std")
    from scipy.spatial.transform import Rotation

    generator = _generator(rng)
    position = configuration.tip_position + generator.normal(scale=position_std, size=3)
    noise = Rotation.from_rotvec(generator.normal(scale=rotation_std, size=3)).as_matrix()
    return position, noise @ configuration.tip_rotation


def read_tensions(
    tensions: np.ndarray, relative_std: float, rng: np.random.Generator
) -> np.ndarray:
    """Load-cell or motor-current tension readings [N], clipped at zero (tendons only pull)."""
    relative_std = nonnegative_float(relative_std, "relative_std")
    tensions = finite_array(tensions, "tensions", [None])
    noise = _generator(rng).normal(scale=relative_std, size=tensions.shape)
    return np.maximum(tensions * (1.0 + noise), 0.0)


def material_arc_lengths(arc_lengths_at_zero_insertion: object, insertion: float) -> np.ndarray:
    r"""Where sensors fixed in the catheter's material are after an insertion, from the exit.

    A grating at :math:`s_0` from the introducer's exit at zero insertion is at
    :math:`s = s_0 + d` after the catheter advanced by the insertion :math:`d` (the material
    comes out of the exit; the free length becomes :math:`L + d`).

    Args:
        arc_lengths_at_zero_insertion: Sensor places :math:`s_0` at zero insertion, from the
            exit, (N,) [m]; >= 0 and at most the catheter's length, which the caller knows.
        insertion: Insertion :math:`d` [m] (negative: pulled back into the introducer).

    Returns:
        The arc lengths :math:`s_0 + d` from the exit, (N,) [m].

    Raises:
        ParameterError: If an input is not finite, ``arc_lengths_at_zero_insertion`` is not a
            1-D array of values >= 0, or a sensor is inside the introducer at this insertion
            (:math:`s_0 + d < 0`; the message names the first one).
    """
    s0 = _vector(arc_lengths_at_zero_insertion, "arc_lengths")
    if s0.ndim != 1:
        raise ParameterError(f"arc_lengths: expected a 1-D array, got shape {s0.shape}")
    if np.any(s0 < 0.0):
        raise ParameterError(
            f"arc_lengths: expected values >= 0 m (from the exit), got {s0[s0 < 0.0][0]!r}"
        )
    d = finite_float(insertion, "insertion")
    s = s0 + d
    inside = np.flatnonzero(s < 0.0)
    if inside.size:
        i = int(inside[0])
        raise ParameterError(
            f"arc_lengths: the sensor at {s0[i]:g} m (zero insertion) is still inside the "
            f"introducer at insertion {d:g} m ({inside.size} sensor(s) inside); read only those "
            f"with arc length >= {-d:g} m"
        )
    return s


@dataclass(frozen=True, eq=False)
class SensorReadings:
    """Noisy sensor readings of one simulated state, as plain arrays (base frame, SI).

    Attributes:
        arc_lengths: Arc lengths of the tracked points, from the introducer's exit, (N,) [m].
        positions: Their measured positions, (N, 3) [m].
        position_std: Noise per coordinate [m].
        curvature_arc_lengths: Arc lengths of the FBG gratings, from the exit, (M,) [m].
        curvatures: Measured body-frame bending curvatures (u1, u2), (M, 2) [1/m].
        curvature_std: Noise [1/m].
        tip_position: Measured tip position, (3,) [m].
        tip_rotation: Measured tip rotation, tip to base frame, (3, 3).
        tip_position_std: Noise of the tip position [m].
        tip_rotation_std: Noise of the tip orientation per axis [rad].
        tensions: Measured proximal tendon tensions, (n_tendons,) [N].
        tension_relative_std: Relative noise of the tensions [-].
        free_length: Length of the catheter out of the introducer [m].
    """

    arc_lengths: np.ndarray
    positions: np.ndarray
    position_std: float
    curvature_arc_lengths: np.ndarray
    curvatures: np.ndarray
    curvature_std: float
    tip_position: np.ndarray
    tip_rotation: np.ndarray
    tip_position_std: float
    tip_rotation_std: float
    tensions: np.ndarray
    tension_relative_std: float
    free_length: float

    def shape_measurement(self, tip: bool = True) -> dict[str, object]:
        """Keyword arguments of the observer's shape measurement (``ShapeMeasurement(**...)``).

        Args:
            tip: Include the tip pose (an EM tracker); false for points and gratings only.
        """
        fields: dict[str, object] = {
            "arc_lengths": self.arc_lengths,
            "positions": self.positions,
            "position_std": self.position_std,
            "curvature_arc_lengths": self.curvature_arc_lengths,
            "curvatures": self.curvatures,
            "curvature_std": self.curvature_std,
        }
        if tip:
            fields.update(
                tip_position=self.tip_position,
                tip_rotation=self.tip_rotation,
                tip_position_std=self.tip_position_std,
                tip_rotation_std=self.tip_rotation_std,
            )
        return fields


def read_state(
    state: object,
    arc_lengths: object,
    curvature_arc_lengths: object,
    *,
    rng: np.random.Generator,
    position_std: float = 1e-4,
    curvature_std: float = 0.05,
    tip_position_std: float = 1e-4,
    tip_rotation_std: float = np.deg2rad(0.5),
    tension_relative_std: float = 0.01,
    material: bool = False,
) -> SensorReadings:
    """Read every sensor of a simulated state: tracked points, FBG gratings, tip pose, tensions.

    The default noise is that of a tracked shape-sensing set-up: 0.1 mm per coordinate, 0.05 1/m
    per curvature, 0.1 mm and 0.5 degrees at the tip, 1 % of each tension.

    Args:
        state: A :class:`models.SimulationState` (its ``equilibrium``, ``tensions`` and
            ``insertion`` are read).
        arc_lengths: Arc lengths of the tracked points [m], (N,): from the exit, or with
            ``material`` at zero insertion.
        curvature_arc_lengths: Arc lengths of the FBG gratings [m], (M,), the same way.
        rng: Random generator.
        position_std: Noise per coordinate of the tracked points [m], >= 0.
        curvature_std: Noise of the curvatures [1/m], >= 0.
        tip_position_std: Noise of the tip position [m], >= 0.
        tip_rotation_std: Noise of the tip orientation per axis [rad], >= 0.
        tension_relative_std: Relative noise of the tensions [-], >= 0.
        material: The sensors are fixed in the catheter's material: their arc lengths are
            given at zero insertion and move with it (:func:`material_arc_lengths`).

    Returns:
        The readings.

    Raises:
        ParameterError: If ``state`` is not a simulation state, an arc length lies outside
            the free length (or a material sensor inside the introducer), or a noise level is
            invalid.
    """
    shape = getattr(state, "equilibrium", None)
    tensions = getattr(state, "tensions", None)
    insertion = getattr(state, "insertion", None)
    free_length = getattr(shape, "free_length", None)
    if shape is None or tensions is None or insertion is None or free_length is None:
        raise ParameterError(
            f"state: expected a models.SimulationState (equilibrium, tensions, insertion), got "
            f"{type(state).__name__}"
        )
    if not isinstance(material, bool):
        raise ParameterError(f"material: expected a bool, got {material!r}")
    generator = _generator(rng)
    noise = {
        name: nonnegative_float(value, name)
        for name, value in [
            ("position_std", position_std),
            ("curvature_std", curvature_std),
            ("tip_position_std", tip_position_std),
            ("tip_rotation_std", tip_rotation_std),
            ("tension_relative_std", tension_relative_std),
        ]
    }
    points, gratings = arc_lengths, curvature_arc_lengths
    if material:
        points = material_arc_lengths(points, insertion)
        gratings = material_arc_lengths(gratings, insertion)
    s = _within(points, free_length, "arc_lengths")
    s_fbg = _within(gratings, free_length, "curvature_arc_lengths")
    position, rotation = read_tip_pose(shape, tip_position_std, tip_rotation_std, generator)
    return SensorReadings(
        arc_lengths=s,
        positions=read_positions(shape, s, position_std, generator),
        position_std=noise["position_std"],
        curvature_arc_lengths=s_fbg,
        curvatures=read_curvatures(shape, s_fbg, curvature_std, generator),
        curvature_std=noise["curvature_std"],
        tip_position=position,
        tip_rotation=rotation,
        tip_position_std=noise["tip_position_std"],
        tip_rotation_std=noise["tip_rotation_std"],
        tensions=read_tensions(tensions, tension_relative_std, generator),
        tension_relative_std=noise["tension_relative_std"],
        free_length=float(free_length),
    )


def _within(arc_lengths: object, free_length: float, name: str) -> np.ndarray:
    """``arc_lengths`` as an increasing 1-D array in [0, free_length] [m]."""
    s = _vector(arc_lengths, name)
    if s.ndim != 1 or s.size == 0:
        raise ParameterError(f"{name}: expected a non-empty 1-D array, got shape {s.shape}")
    outside = (s < 0.0) | (s > free_length * (1.0 + 1e-12))
    if np.any(outside):
        raise ParameterError(
            f"{name}: expected values in [0, {free_length:g}] m (the free length out of the "
            f"introducer), got {s[outside][0]!r}"
        )
    if np.any(np.diff(s) <= 0.0):
        raise ParameterError(f"{name}: expected increasing arc lengths, got {s}")
    return np.minimum(s, free_length)


def _vector(values: object, name: str) -> np.ndarray:
    """``values`` (a scalar or any array) as a finite float array of at least one dimension."""
    ndim = int(np.ndim(values))  # type: ignore[arg-type]  # any input; checked here
    return np.atleast_1d(finite_array(values, name, [None] * ndim))
