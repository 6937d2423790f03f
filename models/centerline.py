r"""A smooth tube: the centreline and radius of a vessel, its arc length and closest points.

The centreline is the cubic spline :math:`c(\sigma)` through the given points, parametrized by
their cumulative chord length :math:`\sigma` (scipy's ``CubicSpline``, not-a-knot ends), so its
tangent and curvature are continuous. The radius :math:`r(\sigma)` is a monotone cubic
(PCHIP-like) through the given radii with zero slope at both ends: continuously differentiable
and never overshooting below the smallest radius given. Beyond its ends the tube goes on
straight along the end tangents with the end radius, so every point of space has a distance.

The tube's wall is the envelope of the balls of radius :math:`r(\sigma)` centred at
:math:`c(\sigma)`. The signed distance from the wall to a point :math:`p` inside (free space
is the lumen) is

.. math::

    d(p) = \max_\sigma \bigl(r(\sigma) - |p - c(\sigma)|\bigr), \qquad
    \nabla_p d = -\frac{p - c(\hat\sigma)}{|p - c(\hat\sigma)|},

at the maximizer :math:`\hat\sigma` (envelope theorem: the derivative through
:math:`\hat\sigma` vanishes, because :math:`\partial_\sigma (r - |p - c|) = 0` there). The
gradient is a unit vector, and the closest wall point is :math:`c(\hat\sigma) + r(\hat\sigma)\,
(p - c)/|p - c|`: the point where the ball :math:`\hat\sigma` touches the envelope. With a
constant radius :math:`\hat\sigma` is the closest centreline parameter and
:math:`d = r - |p - c(\hat\sigma)|`. Where the radius varies, :math:`r` is the radius of the
inscribed balls; the wall meets them at an angle :math:`\alpha` with
:math:`\sin\alpha = dr/ds`, so the lumen's cross-section is wider than :math:`2r` by the
factor :math:`1/\cos\alpha` (0.1 % at a taper :math:`dr/ds = 0.045`). Measuring
:math:`r(\sigma) - |p - c|` at the closest *centreline* parameter instead would keep the
cross-section exactly :math:`2r` but give a gradient longer than 1, by
:math:`\sqrt{1 + (dr/ds)^2}`, not a distance: a contact normal could not be both unit and the
gradient of the gap.

:math:`d` is continuously differentiable except on the tube's medial axis (the centreline
itself, where every direction is equally far, and, in a bend tighter than the radius, the
points equidistant from two wall regions).

:math:`\hat\sigma` is found for all points at once: the best of a dense sampling of the
centreline, then a safeguarded Newton iteration (bisection on the sign of the derivative when
a Newton step leaves the bracket of neighbouring samples).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline, PchipInterpolator

from ._validation import brief, finite_array, real_array
from .exceptions import ParameterError

__all__ = ["Centerline"]

#: Coarse samples per spline interval for the closest-parameter search, at least ...
_SAMPLES_PER_INTERVAL = 8
#: ... and at most this spacing in units of the smallest radius: a point within the tube then
#: has its maximizer within one sample spacing of the best sample.
_SAMPLE_SPACING = 0.25
#: Cap on the coarse samples [-], bounding the (points x samples) work of a query.
_MAX_SAMPLES = 4096
#: Largest (points x samples) block evaluated at once [-] (8 bytes each: 16 MB).
_BLOCK = 2_000_000
#: Newton iterations on the parameter; a point stops iterating once its step is below this
#: fraction of the parameter range (1e-13 m on a 0.1 m vessel: the normal is then exact to
#: ~1e-13 m / |p - c|, far below what a contact solver resolves).
_MAX_ITERATIONS = 60
_STEP_TOLERANCE = 1e-12
#: A Newton step below this fraction of |p - c| [-] is the last one the point needs.
_QUADRATIC = 1e-6
#: Gauss-Legendre nodes per arc-length sub-interval and sub-intervals per spline interval:
#: the speed |c'| is smooth within an interval, so the arc length is exact to ~1e-14.
_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(8)
_SUBINTERVALS = 8
#: A chord shorter than this fraction of the total is a repeated point [-].
_REPEATED = 1e-9
#: Largest taper |dr/ds| accepted [-]: at 1 a ball swallows its neighbours and the wall (their
#: envelope) ceases to exist.
_MAX_TAPER = 1.0
#: Smallest speed |dc/dsigma| accepted along the spline [-] (about 1 under chord-length
#: parametrization); below it the curve (nearly) stops and turns back, a cusp.
_MIN_SPEED = 1e-3


class Centerline:
    """The centreline curve and radius of a tube, with arc length and closest parameters.

    Args:
        points: Centreline points, shape (K, 3), K >= 2, no two consecutive points equal [m].
        radius: Tube radius, a scalar or one value per point, shape (K,) [m], > 0.

    Raises:
        ParameterError: If ``points`` is not a finite (K, 3) array with K >= 2, two
            consecutive points coincide, the spline through them has a cusp, or ``radius``
            has the wrong shape or an entry that is not a finite number > 0.
    """

    def __init__(self, points: object, radius: object) -> None:
        nodes = finite_array(points, "centerline", [None, 3])
        count = nodes.shape[0]
        if count < 2:
            raise ParameterError(
                f"centerline: expected at least 2 points, shape (K, 3) with K >= 2, got {count}"
            )
        chords = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
        repeated = np.flatnonzero(chords <= _REPEATED * chords.sum())
        if repeated.size:
            i = int(repeated[0])
            raise ParameterError(
                f"centerline: points {i} and {i + 1} are the same ({nodes[i].tolist()} m); "
                "expected no repeated consecutive points"
            )
        radii = _radii(radius, count)
        knots = np.concatenate([[0.0], np.cumsum(chords)])
        curve = CubicSpline(knots, nodes, axis=0)
        slopes = PchipInterpolator(knots, radii).derivative()(knots)
        slopes[[0, -1]] = 0.0  # straight cylindrical extensions join with a continuous slope
        radius_poly = CubicHermiteSpline(knots, radii, slopes).c  # (4, K - 1)
        # Piecewise-polynomial coefficients of (x, y, z, r), shape (4, K - 1, 4), highest
        # power first, in the local coordinate sigma - knot.
        self._knots = knots
        self._coefficients = np.concatenate([curve.c, radius_poly[:, :, None]], axis=2)
        self._constant_radius = bool(np.all(radii == radii[0]))
        self.points = nodes
        self.radii = radii
        self._check_speed()
        self._check_taper()
        self._build_arc_length()
        self._build_samples()

    @property
    def parameter_range(self) -> float:
        r"""Chord length of the points, the end value of the parameter :math:`\sigma` [m]."""
        return float(self._knots[-1])

    @property
    def length(self) -> float:
        """Arc length of the smooth centreline between its end points [m]."""
        return float(self._arc_table[-1])

    def evaluate(self, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, first and second derivative of the centreline at parameters ``sigma``.

        Beyond the ends the curve goes straight on along the end tangent.

        Args:
            sigma: Parameters [m], shape (M,), any real values.

        Returns:
            :math:`c`, :math:`c'` and :math:`c''`, each shape (M, 3) ([m], [-], [1/m]).
        """
        value, first, second = self._jet(sigma)
        return value[:, :3], first[:, :3], second[:, :3]

    def radius(self, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Radius and its first and second derivative at parameters ``sigma``.

        Args:
            sigma: Parameters [m], shape (M,).

        Returns:
            :math:`r` [m], :math:`r'` [-] and :math:`r''` [1/m], each shape (M,); constant
            beyond the ends.
        """
        value, first, second = self._jet(sigma)
        return value[:, 3], first[:, 3], second[:, 3]

    def _jet(self, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centreline and radius (columns x, y, z, r) and their first two derivatives, (M, 4).

        One gather of the cubic coefficients and Horner's rule: the closest-parameter search
        calls this once per iteration, so its cost is a handful of numpy calls.
        """
        knots = self._knots
        inside = np.minimum(np.maximum(sigma, 0.0), knots[-1])
        index = np.minimum(knots.searchsorted(inside, "right") - 1, knots.size - 2)
        x = (inside - knots[index])[:, None]
        a, b, c, d = self._coefficients.take(index, axis=1)
        value = ((a * x + b) * x + c) * x + d
        first = (3.0 * a * x + 2.0 * b) * x + c
        second = 6.0 * a * x + 2.0 * b
        beyond = (sigma - inside)[:, None]
        # Straight on beyond the ends: linear in sigma, the radius flat (zero end slope).
        return value + beyond * first, first, np.where(beyond != 0.0, 0.0, second)

    def parameter_at(self, arc_length: np.ndarray) -> np.ndarray:
        r"""The parameter :math:`\sigma` at arc lengths in [0, :attr:`length`] [m].

        Args:
            arc_length: Arc lengths [m], shape (M,), already checked to lie within range.

        Returns:
            Parameters [m], shape (M,), exact to the arc-length quadrature (~1e-14 m).
        """
        table_s, table_sigma = self._arc_table, self._arc_sigma
        j = np.clip(np.searchsorted(table_s, arc_length, side="right") - 1, 0, table_s.size - 2)
        lo, hi = table_sigma[j], table_sigma[j + 1]
        fraction = (arc_length - table_s[j]) / (table_s[j + 1] - table_s[j])
        sigma = lo + fraction * (hi - lo)
        for _ in range(6):  # Newton on S(sigma) = s; S' = |c'| ~ 1, quadratic convergence
            residual = table_s[j] + self._arc_between(lo, sigma) - arc_length
            speed = np.linalg.norm(self.evaluate(sigma)[1], axis=1)
            sigma = np.clip(sigma - residual / speed, lo, hi)
        return sigma

    def closest_parameter(self, points: np.ndarray) -> np.ndarray:
        r"""The maximizer :math:`\hat\sigma` of :math:`r(\sigma) - |p - c(\sigma)|` per point.

        Args:
            points: Points in the tube's frame, shape (N, 3) [m], finite.

        Returns:
            Parameters [m], shape (N,); outside [0, :attr:`parameter_range`] for points
            beyond the ends (on the straight extensions).
        """
        sigma, lo, hi = self._coarse(points)
        if self._constant_radius:
            self._closest_on_centerline(points, sigma, lo, hi)
        else:
            self._maximize(points, sigma, lo, hi)
        return sigma

    def _closest_on_centerline(
        self, points: np.ndarray, sigma: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> None:
        r"""Newton on :math:`|p - c(\sigma)|^2 / 2` within the brackets, in place (constant radius).

        With a constant radius the maximizer of :math:`r - |p - c|` is the closest centreline
        point, the minimizer of the smooth :math:`|p - c|^2 / 2` (on the centreline itself
        :math:`r - |p - c|` has a kink at its maximum, where Newton's steps on it fail).
        Bisection on the sign of :math:`(p - c) \cdot c'` when a step leaves the bracket.
        """
        tolerance = _STEP_TOLERANCE * self._knots[-1]
        active = np.arange(points.shape[0])
        for _ in range(_MAX_ITERATIONS):
            at = sigma[active]
            value, first, second = self._jet(at)
            offset = points[active] - value[:, :3]
            tangent = first[:, :3]
            g = np.einsum("ij,ij->i", offset, tangent)
            dg = np.einsum("ij,ij->i", offset, second[:, :3]) - np.einsum(
                "ij,ij->i", tangent, tangent
            )
            rising = g > 0.0
            low = np.where(rising, at, lo[active])
            high = np.where(rising, hi[active], at)
            # A step only where |p - c|^2 / 2 is convex (np.errstate costs more than this).
            convex = dg < 0.0
            closest = at - g / np.where(convex, dg, -1.0)
            good = convex & (closest >= low) & (closest <= high)
            updated = np.where(good, closest, 0.5 * (low + high))
            sigma[active], lo[active], hi[active] = updated, low, high
            step = np.abs(updated - at)
            # After a Newton step delta the error is ~ delta^2 / |p - c|: a step below 1e-6
            # |p - c| leaves the normal exact to ~1e-12.
            quadratic = _QUADRATIC**2 * np.einsum("ij,ij->i", offset, offset)
            moving = (step > tolerance) & ~(good & (step * step < quadratic))
            active = active[moving]
            if active.size == 0:
                break

    def _maximize(
        self, points: np.ndarray, sigma: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> None:
        r"""Newton on :math:`r(\sigma) - |p - c(\sigma)|` within the brackets, in place."""
        tolerance = _STEP_TOLERANCE * self._knots[-1]
        floor = 1e-12 * self._knots[-1]  # [m]; 1/|p - c| terms stay finite on the axis
        active = np.arange(points.shape[0])
        for _ in range(_MAX_ITERATIONS):
            at, low, high = sigma[active], lo[active], hi[active]
            value, first, second_all = self._jet(at)
            center, tangent, second = value[:, :3], first[:, :3], second_all[:, :3]
            dr, ddr = first[:, 3], second_all[:, 3]
            offset = points[active] - center
            rho = np.maximum(np.sqrt(np.einsum("ij,ij->i", offset, offset)), floor)
            g = np.einsum("ij,ij->i", offset, tangent)
            dg = np.einsum("ij,ij->i", offset, second) - np.einsum("ij,ij->i", tangent, tangent)
            slope = dr + g / rho
            curvature = ddr + dg / rho + g * g / rho**3
            rising = slope > 0.0
            low = np.where(rising, at, low)
            high = np.where(rising, high, at)
            concave = curvature < 0.0
            newton = at - slope / np.where(concave, curvature, -1.0)
            good = concave & (newton >= low) & (newton <= high)
            updated = np.where(good, newton, 0.5 * (low + high))
            sigma[active], lo[active], hi[active] = updated, low, high
            step = np.abs(updated - at)
            # After a Newton step delta the error is ~ delta^2 / |p - c| (f''' ~ 1 / rho^2,
            # f'' ~ 1 / rho), so a step below 1e-6 rho leaves the normal exact to ~1e-12.
            moving = (step > tolerance) & ~(good & (step < _QUADRATIC * rho))
            active = active[moving]
            if active.size == 0:
                break

    def _coarse(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Best sample per point and the bracket of its neighbours (end brackets widened)."""
        samples, sample_r = self._sample_points, self._sample_radius
        count = samples.shape[0]
        best = np.empty(points.shape[0], dtype=np.intp)
        around = np.empty((points.shape[0], 3))  # scores at the best sample's neighbours
        block = max(1, _BLOCK // count)
        squared_samples = np.einsum("ij,ij->i", samples, samples)
        for start in range(0, points.shape[0], block):  # blocks of points, not one by one
            chunk = points[start : start + block]
            squared = (
                np.einsum("ij,ij->i", chunk, chunk)[:, None]
                - 2.0 * chunk @ samples.T
                + squared_samples[None, :]
            )
            score = sample_r[None, :] - np.sqrt(np.maximum(squared, 0.0))
            index = np.argmax(score, axis=1)
            best[start : start + block] = index
            rows = np.arange(chunk.shape[0])
            middle = np.minimum(np.maximum(index, 1), count - 2)
            around[start : start + block] = score[rows[:, None], middle[:, None] + [-1, 0, 1]]
        grid = self._sample_sigma
        sigma = grid[best]
        lo = grid[np.maximum(best - 1, 0)]
        hi = grid[np.minimum(best + 1, count - 1)]
        # The vertex of the parabola through the best sample and its neighbours: a start
        # accurate to O(h^3), which saves Newton one or two iterations.
        centre = np.minimum(np.maximum(best, 1), count - 2)
        left, mid, right = grid[centre - 1], grid[centre], grid[centre + 1]
        f0, f1, f2 = around.T
        d1, d2 = (f1 - f0) / (mid - left), (f2 - f1) / (right - mid)
        bend = (d2 - d1) / (right - left)
        vertex = 0.5 * (left + mid) - 0.5 * d1 / np.where(bend < 0.0, bend, -np.inf)
        sigma = np.where((bend < 0.0) & (vertex > lo) & (vertex < hi), vertex, sigma)
        # On the straight extensions the maximizer is the projection on the end line.
        start_point, start_tangent = self._ends[0]
        end_point, end_tangent = self._ends[1]
        before = (points - start_point) @ start_tangent / (start_tangent @ start_tangent)
        after = grid[-1] + (points - end_point) @ end_tangent / (end_tangent @ end_tangent)
        lo = np.where(best == 0, np.minimum(lo, before), lo)
        hi = np.where(best == count - 1, np.maximum(hi, after), hi)
        # There the projection is the exact maximizer, a better start than the end sample.
        sigma = np.where((best == 0) & (before < 0.0), before, sigma)
        sigma = np.where((best == count - 1) & (after > grid[-1]), after, sigma)
        return sigma, lo, hi

    def _arc_between(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Arc length between parameters lo <= hi of the same sub-interval (Gauss-Legendre)."""
        half = 0.5 * (hi - lo)
        nodes = (0.5 * (hi + lo))[:, None] + half[:, None] * _GAUSS_NODES[None, :]
        speed = np.linalg.norm(self.evaluate(nodes.ravel())[1], axis=1).reshape(nodes.shape)
        return half * (speed @ _GAUSS_WEIGHTS)

    def _build_arc_length(self) -> None:
        fractions = np.linspace(0.0, 1.0, _SUBINTERVALS + 1)[:-1]
        knots = self._knots
        starts = (knots[:-1, None] + np.diff(knots)[:, None] * fractions[None, :]).ravel()
        self._arc_sigma = np.concatenate([starts, knots[-1:]])
        pieces = self._arc_between(self._arc_sigma[:-1], self._arc_sigma[1:])
        self._arc_table = np.concatenate([[0.0], np.cumsum(pieces)])

    def _build_samples(self) -> None:
        knots = self._knots
        spacing = _SAMPLE_SPACING * float(self.radii.min())
        per_interval = np.maximum(_SAMPLES_PER_INTERVAL, np.ceil(np.diff(knots) / spacing))
        total = per_interval.sum()
        if total > _MAX_SAMPLES:
            per_interval = np.maximum(1, np.floor(per_interval * _MAX_SAMPLES / total))
        grid = [
            np.linspace(knots[i], knots[i + 1], int(n), endpoint=False)
            for i, n in enumerate(per_interval)
        ]
        self._sample_sigma = np.concatenate([*grid, knots[-1:]])
        self._sample_points = self.evaluate(self._sample_sigma)[0]
        self._sample_radius = self.radius(self._sample_sigma)[0]
        ends = np.array([0.0, knots[-1]])
        position, tangent, _ = self.evaluate(ends)
        self._ends = ((position[0], tangent[0]), (position[1], tangent[1]))

    def _check_taper(self) -> None:
        if self._constant_radius:
            return
        knots = self._knots
        sigma = np.linspace(0.0, knots[-1], 32 * (knots.size - 1) + 1)
        taper = np.abs(self.radius(sigma)[1]) / np.linalg.norm(self.evaluate(sigma)[1], axis=1)
        if taper.max() >= _MAX_TAPER:
            where = int(np.searchsorted(knots, sigma[int(np.argmax(taper))]))
            raise ParameterError(
                f"radius: changes faster than the centreline advances near point "
                f"{min(where, knots.size - 1)} (|dr/ds| up to {taper.max():.3g}); expected "
                f"|dr/ds| < {_MAX_TAPER:g}, a wall that tapers by less than 45 degrees"
            )

    def _check_speed(self) -> None:
        knots = self._knots
        sigma = np.linspace(0.0, knots[-1], 32 * (knots.size - 1) + 1)
        speed = np.linalg.norm(self.evaluate(sigma)[1], axis=1)
        if speed.min() < _MIN_SPEED:
            where = int(np.searchsorted(knots, sigma[int(np.argmin(speed))]))
            raise ParameterError(
                f"centerline: the smooth curve through the points turns back on itself near "
                f"point {min(where, knots.size - 1)} (speed {speed.min():.2g}, expected about "
                "1); expected points that follow the vessel without doubling back"
            )


def _radii(radius: object, count: int) -> np.ndarray:
    """The radius per centreline point, shape (K,) [m], each finite and > 0."""
    values = real_array(radius, "radius")
    if values.ndim == 0:
        values = np.full(count, float(values))
    elif values.shape != (count,):
        raise ParameterError(
            f"radius: expected a scalar or one value per centerline point, shape ({count},), "
            f"got shape {values.shape}"
        )
    bad = np.flatnonzero(~(np.isfinite(values) & (values > 0.0)))
    if bad.size:
        i = int(bad[0])
        raise ParameterError(
            f"radius: entries must be finite numbers > 0, got {float(values[i])!r} at point {i} "
            f"(radius {brief(values)})"
        )
    return values
