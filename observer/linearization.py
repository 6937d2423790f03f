r"""The fit's problem linearized at a point: equilibrium sensitivities, residuals, normal matrix.

At joint angles :math:`q` and parameters :math:`\theta` (:mod:`observer.layout`), the
equilibrium :math:`r(q; \theta) = 0` linearizes to :math:`\Delta q = -H^{-1}(r + G
\Delta\theta)` (one factorization of the tangent :math:`H`, :math:`G = \partial r / \partial
\theta`), so the weighted residual of the data, the tension prior and the axial prior is
affine in the step: :math:`e_0 + S \Delta\theta`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from models import (
    JOINT_RANGE,
    Configuration,
    ModelError,
    PRBChain,
    StaticsSolver,
    TangentFactor,
)
from models.residual import Problem

from .axial_prior import AxialPrior
from .fit import FrameData
from .introducer import Introducer
from .layout import ParameterLayout
from .measurement import MeasurementModel

__all__ = ["Geometry", "Linearization", "Linearizer"]


@dataclass
class Geometry:
    """What depends on the point (q, theta) only, not on the frame's data.

    Attributes:
        h: Unweighted predictions of the measurements (m,).
        Zr: Equilibrium correction H^-1 r (nv,) [rad].
        ZG: Equilibrium sensitivities H^-1 dr/dtheta (nv, p).
        factor: Factorization of the tangent H.
        stable: Whether the point is a stable equilibrium within the joints' range (tangent
            positive definite, joints within +-pi/2, bends within the tendons' reach).
        tangents: Backbone tangents at the contacts (n_c, 3) [-].
        points: Contact positions (n_c, 3) [m].
        contact_jacobians: Position Jacobians of the contacts (n_c, 3, nv) [m/rad].
        configuration: The chain at q.
        exit_arc_length: Chain arc length of the introducer's exit [m]; ``points`` are in the
            base frame at the exit (0: the chain's base).
        model: The measurement model of the predictions (its sensor layout).
        CZ: C @ [Zr, ZG] with C = dh/dq, unweighted (m, 1 + p): the predictions' equilibrium
            correction and sensitivities, made once per point without forming C
            (:meth:`MeasurementModel.jacobian_product`); every frame's linearization there
            weights them, an O(m p) product.
    """

    h: np.ndarray
    Zr: np.ndarray
    ZG: np.ndarray
    factor: TangentFactor
    stable: bool
    tangents: np.ndarray
    points: np.ndarray
    contact_jacobians: np.ndarray
    configuration: Configuration
    model: MeasurementModel
    CZ: np.ndarray
    exit_arc_length: float = 0.0
    _products: int = field(default=0, init=False, repr=False, compare=False)

    @cached_property
    def C(self) -> np.ndarray:
        """The predictions' Jacobian dh/dq, unweighted (m, nv), made when asked."""
        return self.model.predict(self.configuration)[1]

    def C_times(self, v: np.ndarray) -> np.ndarray:
        """C @ v for a vector v (nv,) (m,).

        The first product goes without forming C (prefix sums); a point asked again (an
        anchor reused frame after frame in a smooth stream) forms C once and multiplies.
        """
        if "C" in self.__dict__ or self._products:
            return self.C @ v
        self._products += 1
        return self.model.jacobian_product(self.configuration, v[:, None])[:, 0]


class _ClampedFactor(TangentFactor):
    """The factor of the free joints' block, for solves of the whole chain's size.

    The joints inside the introducer are not unknowns: their rows of a solution are 0, and
    their rows of a right-hand side (the clamp's reaction) are ignored.
    """

    def __init__(self, free: TangentFactor, first: int, size: int) -> None:
        self._free, self._first, self._size = free, first, size

    def solve(self, rhs: np.ndarray, transpose: bool = False) -> np.ndarray:
        """Solve the free block's system; 0 for the clamped coordinates."""
        x = np.zeros(rhs.shape)
        x[self._first :] = self._free.solve(rhs[self._first :], transpose=transpose)
        return x


@dataclass
class Linearization:
    """The frame's least-squares problem linearized at a point.

    Attributes:
        geometry: What depends on the point only.
        layout: Layout of the parameters (columns of ``S``).
        S: Weighted sensitivities of the residual rows: data (m), tension prior (n_t),
            axial prior (k).
        e0: Weighted residual of the same rows, equilibrium correction included.
        e: Weighted data residual at the point itself (m,).
        weights: The measurement's weights (m,) [1/unit of each component].
        N: Normal matrix S^T S (p, p); unit placeholder curvature for known locations.
        chi2: The objective: data, tension prior and axial prior [-].
        chi2_data: The tests' chi^2: data and tension prior [-].
    """

    geometry: Geometry
    layout: ParameterLayout
    S: np.ndarray
    e0: np.ndarray
    e: np.ndarray
    weights: np.ndarray
    N: np.ndarray
    chi2: float
    chi2_data: float

    @cached_property
    def C_weighted(self) -> np.ndarray:
        """Weighted measurement Jacobian (m, nv), made when asked (the contact proposal)."""
        return self.weights[:, None] * self.geometry.C


class Linearizer:
    """Linearizes the fit at a point, with the last point's geometry cached.

    Args:
        chain: The observer's PRB chain.
        gravity: Gravity in the base frame (3,) [m/s^2], or ``None``.
        fixed_locations: Whether contact locations are known (then not parameters).
        prior: The axial-force prior of wall contacts.
    """

    def __init__(
        self,
        chain: PRBChain,
        gravity: np.ndarray | None,
        fixed_locations: bool,
        prior: AxialPrior,
    ) -> None:
        self.chain = chain
        self.gravity = gravity
        self.fixed_locations = fixed_locations
        self.prior = prior
        self._statics = StaticsSolver(chain)
        self._cache: tuple[tuple, Geometry] | None = None
        #: The last validated statics problem, by its contacts' arc lengths: a frame's fits
        #: keep their places (always, for known locations) and change the loads only.
        self._problem: tuple[bytes, Problem] | None = None

    def forget(self) -> None:
        """Drop the cached geometry."""
        self._cache = None

    def geometry(
        self,
        q: np.ndarray,
        tensions: np.ndarray,
        arc_lengths: Sequence[float],
        forces: Sequence[np.ndarray],
        model: MeasurementModel,
        introducer: Introducer | None = None,
    ) -> Geometry | None:
        """What depends on the point only: equilibrium, its sensitivities, predictions.

        The last one is cached: a streaming frame starts where the previous one ended, so its
        first linearization costs only the new data's residual. ``None`` where the statics
        cannot be evaluated or factorized. With an ``introducer`` that clamps, the clamped
        joints are not unknowns (their rows of the sensitivities are 0).
        """
        clamp = introducer if introducer is not None and introducer.clamps else None
        key = _point_key(q, tensions, arc_lengths, forces, model, clamp)
        cached = self._cache
        if cached is not None and cached[0] == key:
            return cached[1]
        geometry = self._evaluate(q, tensions, arc_lengths, forces, model, clamp)
        if geometry is not None:
            self._cache = (key, geometry)
        return geometry

    def cached(
        self,
        frame: FrameData,
        q: np.ndarray,
        tensions: np.ndarray,
        arc_lengths: Sequence[float],
        forces: Sequence[np.ndarray],
    ) -> bool:
        """Whether the geometry at this point is cached (its linearization costs no evaluation).

        A frame's budget counts only the linearizations that evaluate the equilibrium: a fit
        that starts where the previous stage ended (the streaming shortcut's relinearization,
        the previous fit) gets its first one for free.
        """
        introducer = frame.introducer
        clamp = introducer if introducer is not None and introducer.clamps else None
        key = _point_key(
            np.asarray(q, dtype=float),
            np.asarray(tensions, dtype=float),
            arc_lengths,
            forces,
            frame.model,
            clamp,
        )
        return self._cache is not None and self._cache[0] == key

    def _evaluate(
        self,
        q: np.ndarray,
        tensions: np.ndarray,
        arc_lengths: Sequence[float],
        forces: Sequence[np.ndarray],
        model: MeasurementModel,
        clamp: Introducer | None,
    ) -> Geometry | None:
        chain = self.chain
        n_c = len(arc_lengths)
        layout = ParameterLayout(n_c, chain.catheter.n_tendons)
        try:
            problem = self._point_forces(tensions, arc_lengths, forces)
            if clamp is not None:
                # Set on the fresh problem, as the simulator does (no second validation).
                problem.joint_stiffness = clamp.joint_stiffness
            # One kinematics pass serves the statics and the predictions (as the simulator).
            configuration = Configuration(chain, q)
            jacobian = configuration.joint_jacobian
            kinematics = (jacobian[3:].T.reshape(chain.n_links, -1, 3), configuration.frames)
            evaluation = self._statics.evaluate(
                q, problem, kinematics=kinematics, tension_jacobian=True
            )
            r = evaluation.residual
            assert evaluation.tangent is not None  # asked for
            if clamp is None:
                factor, stable = evaluation.tangent.factor_checked()
            else:
                first = clamp.first_coordinate
                free, stable = evaluation.tangent.trailing(
                    first // chain.dof_per_joint
                ).factor_checked()
                factor = _ClampedFactor(free, first, chain.nv)
                r = r.copy()
                r[:first] = 0.0  # the clamp's reaction
        except (ModelError, ValueError, np.linalg.LinAlgError):
            return None
        if not np.all(np.isfinite(r)):
            return None
        h = model.values(configuration)
        G = np.empty((chain.nv, layout.size))
        tangents, points = np.zeros((0, 3)), np.zeros((0, 3))
        jac = np.zeros((0, 3, chain.nv))
        if n_c:
            s = np.array(arc_lengths)
            jac = configuration.position_jacobians(s)  # (C, 3, nv)
            tangents = configuration.tangents(s)
            points = configuration.positions(s)
            if clamp is not None:
                points[:, 2] -= clamp.exit_arc_length  # the base frame at the exit
            for c in range(n_c):
                G[:, layout.force(c)] = -jac[c].T
            if self.fixed_locations:
                G[:, layout.locations] = 0.0  # known locations are not parameters
            else:
                rate = configuration.position_jacobian_rates(s)
                for c in range(n_c):
                    G[:, layout.location(c)] = -rate[c].T @ forces[c]
        G[:, layout.tensions] = evaluation.tension_jacobian
        try:
            Z = factor.solve(np.column_stack([r, G]))
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(Z)):
            return None
        return Geometry(
            h=h,
            Zr=Z[:, 0],
            ZG=Z[:, 1:],
            factor=factor,
            # A fitted shape must be a stable equilibrium within the joints' range, like any
            # the statics return (models.StaticsSolver): the report checks it.
            stable=stable
            and float(np.max(np.abs(q), initial=0.0)) <= JOINT_RANGE
            and evaluation.tendon_clearance > 0.0,
            tangents=tangents,
            points=points,
            contact_jacobians=jac,
            configuration=configuration,
            model=model,
            CZ=model.jacobian_product(configuration, Z),
            exit_arc_length=0.0 if clamp is None else clamp.exit_arc_length,
        )

    def _point_forces(
        self, tensions: np.ndarray, arc_lengths: Sequence[float], forces: Sequence[np.ndarray]
    ) -> Problem:
        """The statics problem of these loads (the validated one of the same places, reloaded).

        Raises:
            ModelError: On loads the statics refuse (negative tensions, non-finite numbers).
        """
        s = np.array(arc_lengths, dtype=float)
        f = np.array(forces, dtype=float).reshape(-1, 3)
        key = s.tobytes()
        last = self._problem
        t = np.asarray(tensions, dtype=float)
        if (
            last is not None
            and last[0] == key
            and t.shape == last[1].tensions.shape
            and np.all(t >= 0.0)  # (False for NaN)
            and np.all(np.isfinite(t))
            and np.all(np.isfinite(f))
        ):
            template = last[1]
            loads = template.forces.copy()  # the contacts, then the links' weights
            loads[: len(s)] = f
            return replace(template, tensions=t.copy(), forces=loads)
        problem = self._statics.point_force_problem(t, s, f, self.gravity)
        self._problem = (key, problem)
        return replace(problem)  # (the caller may set its joint stiffness: not on the template)

    def linearize(
        self,
        frame: FrameData,
        q: np.ndarray,
        tensions: np.ndarray,
        arc_lengths: Sequence[float],
        forces: Sequence[np.ndarray],
    ) -> Linearization | None:
        """The frame's problem linearized at (q, theta); ``None`` where it cannot be."""
        geometry = self.geometry(q, tensions, arc_lengths, forces, frame.model, frame.introducer)
        if geometry is None:
            return None
        n_c, n_t = len(arc_lengths), self.chain.catheter.n_tendons
        layout = ParameterLayout(n_c, n_t)
        model = frame.model
        w = model.weights
        e = w * (geometry.h - model.targets)
        CZ = geometry.CZ
        prior = (tensions - frame.tensions) / frame.tension_std
        S = np.zeros((model.size + n_t, layout.size))
        S[: model.size] = -w[:, None] * CZ[:, 1:]
        S[model.size :, layout.tensions] = np.diag(1.0 / frame.tension_std)
        e0 = np.concatenate([e - w * CZ[:, 0], prior])
        rows, values = self.prior.rows(
            layout, forces, geometry.tangents, geometry.points, arc_lengths
        )
        S = np.vstack([S, rows])
        e0 = np.concatenate([e0, values])
        N = S.T @ S
        if self.fixed_locations:
            # Known locations are not parameters: no sensitivity, unit placeholder curvature.
            for c in range(n_c):
                k = layout.location(c)
                S[:, k] = 0.0
                N[k, :] = N[:, k] = 0.0
                N[k, k] = 1.0
        return Linearization(
            geometry=geometry,
            layout=layout,
            S=S,
            e0=e0,
            e=e,
            weights=w,
            N=N,
            chi2=float(e @ e + prior @ prior + values @ values),  # the objective
            chi2_data=float(e @ e + prior @ prior),  # the tests' chi^2: data and tensions
        )


def _point_key(
    q: np.ndarray,
    tensions: np.ndarray,
    arc_lengths: Sequence[float],
    forces: Sequence[np.ndarray],
    model: MeasurementModel,
    clamp: Introducer | None,
) -> tuple:
    """What a geometry depends on, as a key of the cache."""
    return (
        q.tobytes(),
        tensions.tobytes(),
        np.array(arc_lengths).tobytes(),
        np.array(forces).tobytes(),
        model.layout,
        0.0 if clamp is None else clamp.exit_arc_length,
    )
