r"""Yaftian: planar tip force from a polynomial centreline fit and the tendon tensions.

Yaftian, "Image-based and learning-based tip force estimation for tendon-driven catheters"
(thesis, Ch. 2-3). The catheter is a planar Euler-Bernoulli beam (Eq. 8). Its centreline,
extracted from an image, is fitted by polynomials in a curve parameter :math:`s \in [0, 1]`
(Eq. 1); the curvature of the fit gives the bending moment :math:`EI / \rho(s)` (Eq. 2, 8);
the moment balance of the part distal to :math:`s` (Eq. 3-7) is linear in the tip force, and
the force is the least-squares solution over :math:`s = 0, 0.1, \dots, 0.9` (Eq. 9-12):

.. math::

    EI\,\kappa(s) = \delta\,(T_1 - T_2) + \Delta X(s)\, f_Y - \Delta Y(s)\, f_X, \qquad
    \Delta(s) = p(1) - p(s), \qquad
    f = (A^T A)^{-1} A^T B

The tensions come from the motor currents, :math:`T = 2 K_m I / D_p` (Eq. 27):
:class:`MotorCurrentModel`.

Coordinates. The model is planar: the centreline must lie in the bending plane of the two
tendons (tendon 1 on the +x side of the base frame, the base axis along +z). Plane coordinates
are :math:`X = z` (along the base axis) and :math:`Y = x` (toward tendon 1); the estimated
force is returned in the base frame with a zero y component. A centreline that leaves the
plane by more than ``planarity_tolerance`` raises :class:`~observer.baselines.MethodLimitError`.

Choices the thesis leaves open, and what this implementation does:

- Signs of Eq. 7: derived again from Eq. 3-6 in the coordinates above (tendon 1 bends the
  tip toward +Y, counter-clockwise curvature positive); the printed matrix A differs only in
  the order and sign convention of its columns.
- Curvature: the exact planar curvature of the fitted curve,
  :math:`\kappa = (X' Y'' - Y' X'') / (X'^2 + Y'^2)^{3/2}` (Eq. 2 as printed drops the
  :math:`X''` term, which is not small under large bending).
- Curve parameter: the normalized chord length of the centreline points (image points carry
  no arc length), with the base point (0, 0) prepended as the clamped origin.
- Polynomial degree: 3 for both coordinates (the thesis gives "degree m and n"): the lowest
  degree whose curvature varies along the length (a constant curvature means no tip force,
  Eq. 9); each higher degree amplifies the position noise in the curvature (the benchmark
  prints degrees 3-6 on the same data).
- Moment arm: :math:`\delta` = the tendon offset of the catheter description.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as P

from models import Catheter

from ..exceptions import InputError
from ._checks import MethodLimitError, array, positive, scalar

__all__ = ["MotorCurrentModel", "YaftianEstimate", "YaftianEstimator"]


@dataclass(frozen=True)
class MotorCurrentModel:
    """Tendon tension from the DC motor current (Yaftian Eq. 27): :math:`T = 2 K_m I / D_p`.

    Attributes:
        motor_constant: Torque constant :math:`K_m` [N*m/A] (thesis: 0.0169 mN*m/mA).
        pulley_diameter: Pulley diameter :math:`D_p` [m] (thesis: 20 mm).
        current_std: Noise of the current reading [A] (used by :meth:`read`; 5 mA assumed,
            about 0.5 % of the 0.9 A range, the thesis gives none).
    """

    motor_constant: float = 0.0169
    pulley_diameter: float = 0.020
    current_std: float = 0.005

    def __post_init__(self) -> None:
        positive(self.motor_constant, "motor_constant")
        positive(self.pulley_diameter, "pulley_diameter")
        scalar(self.current_std, "current_std", low=0.0)

    def tension(self, current: object) -> np.ndarray:
        """Tensions [N] from motor currents [A] (Eq. 27); currents must be >= 0."""
        i = np.atleast_1d(array(current, "current", [None] * np.ndim(current)))  # type: ignore[arg-type]
        if np.any(i < 0.0):
            raise InputError(f"current: expected values >= 0 A, got {i.min():g}")
        return 2.0 * self.motor_constant * i / self.pulley_diameter

    def current(self, tension: object) -> np.ndarray:
        """Noise-free motor currents [A] that hold tensions [N] (Eq. 27 inverted)."""
        t = np.atleast_1d(array(tension, "tension", [None] * np.ndim(tension)))  # type: ignore[arg-type]
        if np.any(t < 0.0):
            raise InputError(f"tension: expected values >= 0 N, got {t.min():g}")
        return t * self.pulley_diameter / (2.0 * self.motor_constant)

    def read(self, tension: object, rng: np.random.Generator) -> np.ndarray:
        """A noisy current reading [A] of motors holding tensions [N] (clipped at 0 A)."""
        i = self.current(tension)
        return np.maximum(i + rng.normal(scale=self.current_std, size=i.shape), 0.0)


@dataclass(frozen=True)
class YaftianEstimate:
    """A planar tip force.

    Attributes:
        force: Tip force in the base frame [N], (3,) (y component 0: the model is planar).
        moment_residual: RMS of the moment balance left over at the sample points [N*m].
        solve_time: Time of the estimate [s].
    """

    force: np.ndarray
    moment_residual: float
    solve_time: float

    @property
    def in_contact(self) -> bool:
        """The thesis's contact test (Sec. 4.3.1): a force of more than 1 mN."""
        return bool(np.linalg.norm(self.force) > 1e-3)


class YaftianEstimator:
    """Yaftian's pseudo-inverse tip force (Eq. 7-12) from a planar centreline and tensions.

    Args:
        catheter: A catheter with one uniform section and two antipodal tendons (the thesis's
            catheter; :func:`models.presets.yaftian`).
        degree: Degree of the polynomial fit of each coordinate.
        sample_points: Curve parameters at which the moment balance is written (Eq. 11).
        planarity_tolerance: Largest out-of-plane (y) coordinate accepted [m]; default 2 %
            of the length.
    """

    def __init__(
        self,
        catheter: Catheter,
        degree: int = 3,
        sample_points: object = None,
        planarity_tolerance: float | None = None,
    ) -> None:
        if not isinstance(catheter, Catheter):
            raise InputError(f"catheter: expected a models.Catheter, got {type(catheter).__name__}")
        if len(catheter.sections) != 1:
            raise MethodLimitError(
                f"YaftianEstimator: the model is one uniform beam (one EI), {catheter.name!r} "
                f"has {len(catheter.sections)} sections"
            )
        if catheter.n_tendons != 2 or not np.isclose(
            abs(np.cos(catheter.tendons[0].angle - catheter.tendons[1].angle)), 1.0
        ):
            raise MethodLimitError(
                "YaftianEstimator: the model is planar with two antipodal tendons, "
                f"{catheter.name!r} has {catheter.n_tendons} tendons"
            )
        if isinstance(degree, bool) or not isinstance(degree, int) or not 2 <= degree <= 12:
            raise InputError(f"degree: expected an integer in [2, 12], got {degree!r}")
        self.catheter = catheter
        self.degree = degree
        self.bending_stiffness = catheter.sections[0].bending_stiffness  # [N*m^2]
        self.moment_arm = catheter.tendons[0].offset  # [m]
        points = np.arange(10) / 10.0 if sample_points is None else sample_points
        self.sample_points = array(points, "sample_points", [None])
        if self.sample_points.size < 2 or np.any(
            (self.sample_points < 0) | (self.sample_points >= 1)
        ):
            raise InputError("sample_points: expected at least 2 curve parameters in [0, 1)")
        tolerance = 0.02 * catheter.length if planarity_tolerance is None else planarity_tolerance
        self.planarity_tolerance = positive(tolerance, "planarity_tolerance")
        # Rotation taking tendon 1's direction to +x (the bending plane to x-z).
        self._angle = catheter.tendons[0].angle

    def plane_points(self, positions: object) -> np.ndarray:
        """Centreline points (N, 3) [m] in the base frame to plane coordinates (N, 2) [m].

        Raises:
            InputError: On a wrong shape, NaN, fewer points than the fit needs.
            MethodLimitError: If the points leave the bending plane (a 3D shape).
        """
        p = array(positions, "positions", [None, 3])
        if p.shape[0] < self.degree + 1:
            raise InputError(
                f"positions: a degree-{self.degree} fit needs at least {self.degree + 1} "
                f"points, got {p.shape[0]}"
            )
        c, s = np.cos(self._angle), np.sin(self._angle)
        toward = p[:, 0] * c + p[:, 1] * s  # along tendon 1's side [m]
        across = -p[:, 0] * s + p[:, 1] * c  # out of the bending plane [m]
        out = float(np.max(np.abs(across)))
        if out > self.planarity_tolerance:
            raise MethodLimitError(
                f"YaftianEstimator: the model is planar; the centreline leaves the bending "
                f"plane by {1e3 * out:.2f} mm (tolerance {1e3 * self.planarity_tolerance:.2f} "
                "mm): a 3D shape needs observer.ContactObserver"
            )
        return np.column_stack([p[:, 2], toward])

    def estimate(self, positions: object, tensions: object) -> YaftianEstimate:
        """Tip force from one centreline and the two tensions (Eq. 7-12).

        Args:
            positions: Centreline points from base to tip in the base frame, (N, 3) [m]
                (an image gives them in the bending plane; the base point may be omitted).
            tensions: Tendon tensions (T1, T2) [N], >= 0 (e.g. from
                :meth:`MotorCurrentModel.tension`).

        Returns:
            The estimate; the force lies in the bending plane.
        """
        start = time.perf_counter()
        plane = self.plane_points(positions)
        T = array(tensions, "tensions", [2])
        if np.any(T < 0.0):
            raise InputError(f"tensions: expected values >= 0 N, got {T.tolist()}")
        if np.linalg.norm(plane[0]) > 1e-9:
            plane = np.vstack([np.zeros(2), plane])  # the clamped base
        chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(plane, axis=0), axis=1))])
        u = chord / chord[-1]
        coef_x = P.polyfit(u, plane[:, 0], self.degree)  # Eq. 1
        coef_y = P.polyfit(u, plane[:, 1], self.degree)
        s = self.sample_points
        dx, dy = P.polyval(s, P.polyder(coef_x)), P.polyval(s, P.polyder(coef_y))
        ddx, ddy = P.polyval(s, P.polyder(coef_x, 2)), P.polyval(s, P.polyder(coef_y, 2))
        curvature = (dx * ddy - dy * ddx) / (dx**2 + dy**2) ** 1.5  # Eq. 2 [1/m]
        tip = np.array([P.polyval(1.0, coef_x), P.polyval(1.0, coef_y)])
        delta = tip - np.column_stack([P.polyval(s, coef_x), P.polyval(s, coef_y)])
        A = np.column_stack([-delta[:, 1], delta[:, 0]])  # columns (f_X, f_Y), Eq. 7, 10-11
        B = self.bending_stiffness * curvature - self.moment_arm * (T[0] - T[1])
        f_plane, *_ = np.linalg.lstsq(A, B, rcond=None)  # Eq. 12
        residual = float(np.sqrt(np.mean((A @ f_plane - B) ** 2)))
        c, sn = np.cos(self._angle), np.sin(self._angle)
        force = np.array([f_plane[1] * c, f_plane[1] * sn, f_plane[0]])
        return YaftianEstimate(force, residual, time.perf_counter() - start)
