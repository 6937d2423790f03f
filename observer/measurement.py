"""Shape measurements and the measurement model the observer fits.

A :class:`ShapeMeasurement` holds one frame of shape sensing, in SI units, with its noise: any
non-empty combination of backbone positions (trackers, markers, a shape-sensing fiber), FBG
bending curvatures, and an EM-tracked tip pose. The observer turns it into a weighted residual
:math:`W (h(q) - y)` whose Jacobian it builds from the PRB kinematics.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from models import Configuration, PRBChain, SymbolicChain

from ._checks import float_array, numbers
from .exceptions import InputError
from .jacobian_products import curvature_jacobian_products, point_jacobian_products

__all__ = ["ShapeMeasurement"]

#: The fields of :class:`ShapeMeasurement` that hold arrays after validation.
_ARRAY_FIELDS = (
    "arc_lengths",
    "positions",
    "position_std",
    "curvature_arc_lengths",
    "curvatures",
    "curvature_std",
    "tip_position",
    "tip_rotation",
    "tip_position_std",
    "tip_rotation_std",
)


def _std(value: object, name: str, rows: int, columns: int) -> np.ndarray:
    """A standard deviation given as a scalar, per axis (columns,) or per entry (rows, columns).

    ``np.inf`` marks a component as not observed. Returns a (rows, columns) array.
    """
    array = numbers(value, name)
    if array.shape not in ((), (columns,), (rows, columns)):
        raise InputError(
            f"{name}: expected a scalar, shape ({columns},) or ({rows}, {columns}), "
            f"got {array.shape}"
        )
    if np.any(np.isnan(array)) or np.any(array <= 0.0):
        raise InputError(f"{name}: standard deviations must be > 0 (np.inf = unobserved)")
    return np.broadcast_to(array, (rows, columns)).copy()


@dataclass(frozen=True, eq=False)
class ShapeMeasurement:
    """One frame of shape sensing, with its noise.

    Args:
        arc_lengths: Arc lengths of the tracked backbone points, increasing, (N,) [m].
        positions: Their measured positions in the base frame, (N, 3) [m].
        position_std: Noise per coordinate [m]: scalar, per axis (3,) or per entry (N, 3);
            ``np.inf`` for a coordinate that is not observed (e.g. depth in fluoroscopy).
        curvature_arc_lengths: Arc lengths of the FBG gratings, increasing, (M,) [m].
        curvatures: Measured body-frame bending curvatures (u1, u2), (M, 2) [1/m].
        curvature_std: Noise [1/m]: scalar, per component (2,) or per entry (M, 2).
        tip_position: Measured tip position in the base frame (3,) [m].
        tip_rotation: Measured tip rotation, tip to base frame (3, 3).
        tip_position_std: Noise of the tip position [m], scalar or (3,).
        tip_rotation_std: Noise of the tip orientation [rad], scalar or (3,) (base-frame
            rotation vector).

    The validated arrays are copies of the inputs and read-only: changing the arrays passed
    in afterwards does not change the measurement, and writing to its arrays raises
    ``ValueError``.

    Raises:
        InputError: On entries that are not numbers (strings and bools included), NaN or
            infinite values, mismatched lengths, arc lengths that do not increase,
            nonpositive stds, or a measurement with nothing in it.
    """

    arc_lengths: np.ndarray | None = None
    positions: np.ndarray | None = None
    position_std: float | np.ndarray = 1e-4
    curvature_arc_lengths: np.ndarray | None = None
    curvatures: np.ndarray | None = None
    curvature_std: float | np.ndarray = 0.05
    tip_position: np.ndarray | None = None
    tip_rotation: np.ndarray | None = None
    tip_position_std: float | np.ndarray | None = None
    tip_rotation_std: float | np.ndarray | None = None

    def __post_init__(self) -> None:
        setter = object.__setattr__
        if (self.arc_lengths is None) != (self.positions is None):
            raise InputError("arc_lengths and positions: give both or neither")
        if self.arc_lengths is not None:
            s = _increasing(float_array(self.arc_lengths, "arc_lengths", (None,)), "arc_lengths")
            p = float_array(self.positions, "positions", (None, 3))
            if len(p) != len(s):
                raise InputError(
                    f"positions: {len(p)} rows for {len(s)} arc_lengths (they must match)"
                )
            setter(self, "arc_lengths", s)
            setter(self, "positions", p)
            setter(self, "position_std", _std(self.position_std, "position_std", len(s), 3))
        if (self.curvature_arc_lengths is None) != (self.curvatures is None):
            raise InputError("curvature_arc_lengths and curvatures: give both or neither")
        if self.curvature_arc_lengths is not None:
            s = _increasing(
                float_array(self.curvature_arc_lengths, "curvature_arc_lengths", (None,)),
                "curvature_arc_lengths",
            )
            u = float_array(self.curvatures, "curvatures", (None, 2))
            if len(u) != len(s):
                raise InputError(
                    f"curvatures: {len(u)} rows for {len(s)} curvature_arc_lengths (must match)"
                )
            setter(self, "curvature_arc_lengths", s)
            setter(self, "curvatures", u)
            setter(self, "curvature_std", _std(self.curvature_std, "curvature_std", len(s), 2))
        if self.tip_position is not None:
            setter(self, "tip_position", float_array(self.tip_position, "tip_position", (3,)))
            if self.tip_position_std is None:
                raise InputError("tip_position_std: required with tip_position [m]")
            setter(
                self,
                "tip_position_std",
                _std(self.tip_position_std, "tip_position_std", 1, 3)[0],
            )
        if self.tip_rotation is not None:
            rotation = float_array(self.tip_rotation, "tip_rotation", (3, 3))
            if not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6) or (
                np.linalg.det(rotation) < 0
            ):
                raise InputError("tip_rotation: expected a rotation matrix (orthonormal, det +1)")
            setter(self, "tip_rotation", rotation)
            if self.tip_rotation_std is None:
                raise InputError("tip_rotation_std: required with tip_rotation [rad]")
            setter(
                self,
                "tip_rotation_std",
                _std(self.tip_rotation_std, "tip_rotation_std", 1, 3)[0],
            )
        if self.size == 0:
            raise InputError(
                "ShapeMeasurement: nothing is observed; give positions, curvatures and/or a "
                "tip pose with finite standard deviations"
            )
        # The arrays are the measurement's own copies: read-only, so that neither a later
        # change of the caller's arrays nor a write to these can alter a validated frame.
        for name in _ARRAY_FIELDS:
            array = getattr(self, name)
            if isinstance(array, np.ndarray):  # (an unused std keeps its default scalar)
                array.setflags(write=False)

    @property
    def size(self) -> int:
        """Number of observed scalar components (finite std)."""
        total = 0
        if self.arc_lengths is not None:
            total += int(np.isfinite(np.asarray(self.position_std)).sum())
        if self.curvature_arc_lengths is not None:
            total += int(np.isfinite(np.asarray(self.curvature_std)).sum())
        if self.tip_position is not None:
            total += int(np.isfinite(np.asarray(self.tip_position_std, dtype=float)).sum())
        if self.tip_rotation is not None:
            total += int(np.isfinite(np.asarray(self.tip_rotation_std, dtype=float)).sum())
        return total

    def check_range(self, length: float) -> None:
        """Raise :class:`InputError` if an arc length is outside the catheter [0, length]."""
        for name in ("arc_lengths", "curvature_arc_lengths"):
            s = getattr(self, name)
            if s is not None and (s[0] < 0.0 or s[-1] > length * (1 + 1e-9)):
                raise InputError(
                    f"{name}: must lie in [0, {length:g}] m (the catheter), got "
                    f"[{s[0]:g}, {s[-1]:g}]"
                )


def _increasing(s: np.ndarray, name: str) -> np.ndarray:
    if len(s) == 0:
        raise InputError(f"{name}: empty; omit it instead")
    if np.any(np.diff(s) <= 0.0):
        raise InputError(f"{name}: must be strictly increasing, got {s}")
    return s


def _rotation_log(rotation: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix (3,) [rad]."""
    cos = np.clip(0.5 * (np.trace(rotation) - 1.0), -1.0, 1.0)
    angle = np.arccos(cos)
    axis_sin = 0.5 * np.array(
        [
            rotation[2, 1] - rotation[1, 2],
            rotation[0, 2] - rotation[2, 0],
            rotation[1, 0] - rotation[0, 1],
        ]
    )
    if angle < 1e-6:
        return axis_sin  # sin(angle) ~ angle
    return axis_sin * (angle / np.sin(angle))


class MeasurementModel:
    """Weighted residual :math:`e = W (h(q) - y)` of one measurement and its Jacobian.

    Unobserved components (infinite std) are dropped. The tip-orientation residual is the
    base-frame rotation vector of :math:`R(q) R_{meas}^T`; its Jacobian uses the angular
    Jacobian (exact at zero error, where a converged fit on consistent data ends).
    """

    def __init__(self, chain: PRBChain, measurement: ShapeMeasurement) -> None:
        measurement.check_range(chain.catheter.length)
        self.chain = chain
        self.measurement = m = measurement
        weights = []
        targets = []
        # (After validation every std is an array, and each block has its values.)
        if m.arc_lengths is not None:
            weights.append((1.0 / np.asarray(m.position_std)).ravel())
            targets.append(np.asarray(m.positions).ravel())
        if m.curvature_arc_lengths is not None:
            weights.append((1.0 / np.asarray(m.curvature_std)).ravel())
            targets.append(np.asarray(m.curvatures).ravel())
        if m.tip_position is not None:
            weights.append(1.0 / np.asarray(m.tip_position_std, dtype=float))
            targets.append(m.tip_position)
        if m.tip_rotation is not None:
            weights.append(1.0 / np.asarray(m.tip_rotation_std, dtype=float))
            targets.append(np.zeros(3))
        weight = np.concatenate(weights)
        self._keep = weight > 0.0
        self.weights = weight[self._keep]
        self.targets = np.concatenate(targets)[self._keep]
        self.size = int(self._keep.sum())

    @property
    def keep(self) -> np.ndarray:
        """Which components of the full measurement vector are observed (finite std), bool."""
        return self._keep

    @property
    def layout(self) -> bytes:
        """What the predictions depend on (arc lengths, observed components), as a key."""
        rotation = self.measurement.tip_rotation
        return self._key(rotation.tobytes() if rotation is not None else b"-")

    @cached_property
    def structure(self) -> bytes:
        """:attr:`layout` without the measured tip rotation.

        The measured rotation only shifts the orientation residual (see
        :meth:`rotation_residual`), so linearizations made for one frame hold for the next.
        """
        return self._key(b"r" if self.measurement.tip_rotation is not None else b"-")

    def _key(self, rotation: bytes) -> bytes:
        m = self.measurement
        parts = [
            np.asarray(x, dtype=float).tobytes() if x is not None else b"-"
            for x in (m.arc_lengths, m.curvature_arc_lengths)
        ]
        parts += [b"t" if m.tip_position is not None else b"-", rotation]
        return b"|".join([*parts, self._keep.tobytes()])

    @property
    def rotation_rows(self) -> np.ndarray:
        """Indices of the observed tip-orientation components in the residual vector."""
        if self.measurement.tip_rotation is None:
            return np.zeros(0, dtype=int)
        first = len(self._keep) - 3
        kept = np.flatnonzero(self._keep)
        return np.flatnonzero(kept >= first)

    def rotation_residual(self, tip_rotation: np.ndarray) -> np.ndarray:
        """Observed orientation components for a predicted tip rotation (3, 3), unweighted [rad]."""
        measured = self.measurement.tip_rotation
        assert measured is not None  # only called when the rotation is observed
        error = _rotation_log(tip_rotation @ measured.T)
        return error[self._keep[-3:]]

    def evaluate(self, configuration: Configuration) -> tuple[np.ndarray, np.ndarray]:
        """Weighted residual (size,) [-] and its Jacobian (size, nv) [1/rad] at a configuration."""
        h, C = self.predict(configuration)
        return self.weights * (h - self.targets), self.weights[:, None] * C

    def symbolic_parts(self, symbolic: SymbolicChain, q: ca.SX) -> tuple[list, Any]:
        """CasADi expressions of the predictions before the orientation residual.

        Returns:
            The parts of the full component vector up to the tip position (positions
            x1 y1 z1 x2 ..., curvatures u1 u2 per grating, tip position), as :meth:`predict`
            orders them, and the tip rotation (3, 3) if it is observed, else ``None``; the
            ``keep`` selection is not applied.
        """
        m = self.measurement
        parts = []
        if m.arc_lengths is not None:
            points = symbolic.point_function(symbolic.links_at(m.arc_lengths))
            parts.append(ca.vec(points(q, m.arc_lengths)))
        if m.curvature_arc_lengths is not None:
            curvature = symbolic.curvature_function(m.curvature_arc_lengths)(q)
            parts.append(ca.vec(curvature[:2, :]))
        length = [self.chain.catheter.length]
        if m.tip_position is not None:
            parts.append(symbolic.point_function(symbolic.links_at(length))(q, length))
        rotation = symbolic.tip_rotation(q) if m.tip_rotation is not None else None
        return parts, rotation

    def prediction_function(self, symbolic: SymbolicChain) -> ca.Function:
        """CasADi ``Function`` q -> the input of :meth:`values_from`.

        Its output: the components before the orientation residual, then the tip rotation
        (column-major) if it is observed.
        """
        q = ca.SX.sym("q", self.chain.nv)
        parts, rotation = self.symbolic_parts(symbolic, q)
        if rotation is not None:
            parts.append(ca.vec(rotation))
        return ca.Function("predictions", [q], [ca.vertcat(*parts)])

    def values_from(self, raw: np.ndarray) -> np.ndarray:
        """The values of :meth:`predict` from the output of :meth:`prediction_function`."""
        if self.measurement.tip_rotation is None:
            return raw[self._keep]
        rotation = raw[-9:].reshape(3, 3, order="F")
        error = _rotation_log(rotation @ self.measurement.tip_rotation.T)
        return np.concatenate([raw[:-9], error])[self._keep]

    def values(self, configuration: Configuration) -> np.ndarray:
        """Predicted observed components (size,), unweighted: :meth:`predict` without C."""
        m = self.measurement
        values = []
        if m.arc_lengths is not None:
            values.append(configuration.positions(m.arc_lengths).ravel())
        if m.curvature_arc_lengths is not None:
            values.append(configuration.curvatures(m.curvature_arc_lengths)[:, :2].ravel())
        if m.tip_position is not None:
            values.append(configuration.tip_position)
        if m.tip_rotation is not None:
            values.append(_rotation_log(configuration.tip_rotation @ m.tip_rotation.T))
        return np.concatenate(values)[self._keep]

    def jacobian_product(self, configuration: Configuration, X: np.ndarray) -> np.ndarray:
        """The Jacobian of :meth:`predict` times ``X`` (nv, k): (size, k), unweighted.

        Without forming the Jacobian (:mod:`observer.jacobian_products`): O(nv k) instead of
        O(size nv k), the same numbers to rounding.
        """
        m = self.measurement
        chain = self.chain
        k = X.shape[1]
        parts = []
        if m.arc_lengths is not None:
            products = point_jacobian_products(chain, configuration, m.arc_lengths, X)
            parts.append(products.reshape(-1, k))
        if m.curvature_arc_lengths is not None:
            products = curvature_jacobian_products(chain, configuration, m.curvature_arc_lengths, X)
            parts.append(products[:, :2].reshape(-1, k))
        length = np.array([chain.catheter.length])
        if m.tip_position is not None:
            parts.append(point_jacobian_products(chain, configuration, length, X)[0])
        if m.tip_rotation is not None:  # every coordinate turns the tip: the axes
            parts.append(configuration.joint_jacobian[3:] @ X)
        return np.concatenate(parts)[self._keep]

    def predict(self, configuration: Configuration) -> tuple[np.ndarray, np.ndarray]:
        """Predicted observed components (size,) and their Jacobian (size, nv), unweighted.

        The tip-orientation components are the rotation vector of the measured rotation's
        error, so they depend on the measurement too (see :attr:`layout`).
        """
        m = self.measurement
        values, jacobians = [], []
        if m.arc_lengths is not None:
            values.append(configuration.positions(m.arc_lengths).ravel())
            jacobians.append(
                configuration.position_jacobians(m.arc_lengths).reshape(-1, self.chain.nv)
            )
        if m.curvature_arc_lengths is not None:
            s = m.curvature_arc_lengths
            values.append(configuration.curvatures(s)[:, :2].ravel())
            jacobians.append(configuration.curvature_jacobians(s)[:, :2].reshape(-1, self.chain.nv))
        length = [self.chain.catheter.length]
        if m.tip_position is not None:
            values.append(configuration.tip_position)
            jacobians.append(configuration.position_jacobians(length)[0])
        if m.tip_rotation is not None:
            values.append(_rotation_log(configuration.tip_rotation @ m.tip_rotation.T))
            jacobians.append(configuration.rotation_jacobians(length)[0])
        return np.concatenate(values)[self._keep], np.concatenate(jacobians)[self._keep]
