"""A streaming frame's problem on an affine model of the predictions, solved by one QP.

On an :class:`observer.anchor.Anchor` the frame's least squares (data, tension prior, axial
prior) is exact for the affine model: one QP with the linearized cones, the locations kept on
the links where the anchor's sensitivities hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from models import PRBChain

from .anchor import Anchor
from .axial_prior import AXIAL_PRIOR_FLOOR, AxialPrior
from .cones import Cones
from .fit import Fit, FrameData, WarmStart
from .layout import ParameterLayout
from .qp import QPSolver

__all__ = ["AffineSystems", "System"]

#: Largest relative change of a contact's lateral force (which scales its axial prior) between
#: the point the prior is linearized about and the fit [-] ...
_PRIOR_TOLERANCE = 0.05
#: ... enforced by this many affine fits at most, each about the previous one's forces [-].
_PRIOR_REPEATS = 3


@dataclass
class System:
    """A streaming frame's least-squares problem on an affine model, about its warm start.

    Minimize ||e0 + S step||^2 subject to G step <= g and lb <= step <= ub (the normal
    matrix N = S^T S); the locations stay on the links of [low, high] [m].

    Attributes:
        theta: The warm start's parameters (p,).
        h: Affine predictions there, unweighted (size,).
        S: Weighted sensitivities: data, tension prior, axial prior rows.
        e0: Weighted residual at theta, same rows.
        N: Normal matrix (p, p).
        G: Linearized cones, or ``None``.
        g: Their bounds, or ``None``.
        lb: Lower step bounds (p,).
        ub: Upper step bounds (p,).
        low: Proximal ends of the locations' links [m], ``None`` for known locations.
        high: Distal ends of the locations' links [m], ``None`` for known locations.
    """

    theta: np.ndarray
    h: np.ndarray
    S: np.ndarray
    e0: np.ndarray
    N: np.ndarray
    G: np.ndarray | None
    g: np.ndarray | None
    lb: np.ndarray
    ub: np.ndarray
    low: np.ndarray | None
    high: np.ndarray | None


class AffineSystems:
    """Builds and solves streaming frames' problems on affine models.

    Args:
        chain: The observer's PRB chain (link spans).
        prior: The axial prior, linearized about the warm start's forces.
        cones: The friction cones, likewise.
        qp: The QP backend.
        fixed_locations: Whether contact locations are known.
    """

    def __init__(
        self,
        chain: PRBChain,
        prior: AxialPrior,
        cones: Cones,
        qp: QPSolver,
        fixed_locations: bool,
    ) -> None:
        self.chain = chain
        self.prior = prior
        self.cones = cones
        self.qp = qp
        self.fixed_locations = fixed_locations

    def build(self, frame: FrameData, anchor: Anchor, warm: WarmStart) -> System:
        """The frame's least-squares problem on the affine model of ``anchor``, about ``warm``.

        The axial prior and the cones are linearized about the warm start's forces, with the
        anchor's tangents; the locations are bounded to the anchor's links.
        """
        model = frame.model
        layout = ParameterLayout(len(warm.arc_lengths), self.chain.catheter.n_tendons)
        n_p, n_t = layout.size, layout.n_tendons
        theta = warm.theta
        w = model.weights
        h = anchor.predictions(model) + anchor.D @ (theta - anchor.theta)
        prior = (warm.tensions - frame.tensions) / frame.tension_std
        S = np.zeros((model.size + n_t, n_p))
        S[: model.size] = w[:, None] * anchor.D
        S[model.size :, layout.tensions] = np.diag(1.0 / frame.tension_std)
        e0 = np.concatenate([w * (h - model.targets), prior])
        rows, values = self.prior.rows(
            layout, warm.forces, anchor.tangents, anchor.points, warm.arc_lengths
        )
        S = np.vstack([S, rows])
        e0 = np.concatenate([e0, values])
        N = S.T @ S
        lb = np.full(n_p, -np.inf)
        ub = np.full(n_p, np.inf)
        k = layout.location_indices
        low = high = None
        if self.fixed_locations:
            N[k, :] = N[:, k] = 0.0
            N[k, k] = 1.0
            lb[k] = ub[k] = 0.0
        else:
            low, high = self._link_span(anchor.arc_lengths)
            lb[k] = low - np.array(warm.arc_lengths)
            ub[k] = high - np.array(warm.arc_lengths)
            held = [self.cones.holds_at_cap(s) for s in warm.arc_lengths]  # see GaussNewton
            lb[k[held]] = ub[k[held]] = 0.0
        lb[layout.tensions] = -warm.tensions
        G, g = self.cones.linearized(
            layout, warm.forces, anchor.tangents, anchor.points, warm.arc_lengths
        )
        return System(theta, h, S, e0, N, G, g, lb, ub, low, high)

    def consistent_fit(
        self,
        frame: FrameData,
        anchor: Anchor,
        warm: WarmStart,
        first: tuple[Fit, System] | None = None,
    ) -> tuple[Fit, System] | None:
        """The frame's affine fit, with the axial prior and the cones at its own forces.

        They are linearized about the warm start's forces, but the prior's width scales with
        the lateral force, which may jump between frames (tripled from 20 to 60 mN, the
        prior would be three times too tight, in the fit and in its covariance). While a
        contact's lateral force at the fit differs from the warm start's by more than
        ``_PRIOR_TOLERANCE``, the system is expanded about the fit and solved again.

        ``first``: the fit of :meth:`build` about ``warm`` by :meth:`linear_fit` and its
        system, if the caller has it already (the first of the repeats).
        """
        system = self.build(frame, anchor, warm) if first is None else first[1]
        for repeat in range(_PRIOR_REPEATS):
            fit = first[0] if repeat == 0 and first is not None else None
            if fit is None:
                fit = self.linear_fit(frame, anchor, system)
            if fit is None:
                return None
            before, _, _ = fit.layout.unpack(system.theta)
            if all(
                _prior_holds(old, new, tangent)
                for old, new, tangent in zip(before, fit.forces, anchor.tangents, strict=True)
            ):
                return fit, system
            system = self.build(
                frame, anchor, WarmStart(fit.q, fit.tensions, fit.arc_lengths, fit.forces)
            )
        return None

    def shifted(self, frame: FrameData, system: System, anchor: Anchor) -> System:
        """``system`` with the predictions of another affine model with the same sensitivities.

        The priors, cones and bounds stay as they are: only the data residual moves.
        """
        model = frame.model
        h = anchor.predictions(model) + anchor.D @ (system.theta - anchor.theta)
        e0 = system.e0.copy()
        e0[: model.size] = model.weights * (h - model.targets)
        return replace(system, h=h, e0=e0)

    def stops(self, system: System, arc_lengths: list[float]) -> np.ndarray:
        """Where each location stopped: +1 at its link's distal joint, -1 at its proximal one.

        0 if it is free, or stopped at the tip or at the first joint (the ends of the range).
        """
        stops = np.zeros(len(arc_lengths), dtype=int)
        if system.low is not None and system.high is not None and len(arc_lengths):
            s = np.array(arc_lengths)
            stops[(s >= system.high - 1e-12) & (system.high < self.chain.catheter.length)] = 1
            # (The first joint bounds the locations, like the tip: the base stub is not a link.)
            first_joint = self.chain.joint_arc_lengths[0]
            stops[(s <= system.low + 1e-12) & (system.low > first_joint)] = -1
        return stops

    def linear_fit(self, frame: FrameData, anchor: Anchor, system: System) -> Fit | None:
        """One QP: the frame's fit on the affine model of ``anchor`` (exact for it)."""
        model = frame.model
        layout = anchor.layout
        n_c, n_t = layout.n_contacts, layout.n_tendons
        lb, ub = system.lb, system.ub
        result = self.qp.solve(system.N, system.S.T @ system.e0, system.G, system.g, lb, ub)
        if not result.ok or result.x is None:
            return None
        step = np.clip(result.x, lb, ub)
        residual = system.e0 + system.S @ step
        theta = system.theta + step
        forces, arc_lengths, tensions = layout.unpack(theta)
        # A location stopped at a joint: the affine model ends there (the backbone turns).
        edge = bool(np.any(self.stops(system, arc_lengths)))
        delta = theta - anchor.theta
        return Fit(
            q=anchor.q + anchor.dq @ delta,
            tensions=tensions,
            arc_lengths=arc_lengths,
            forces=forces,
            chi_square=float(residual[: model.size + n_t] @ residual[: model.size + n_t]),
            normal_matrix=system.N,
            converged=True,
            iterations=0,
            search_incomplete=edge,
            predictions=system.h + anchor.D @ step,  # checked against the true model
            sensitivity=system.S,
            augmented_residual=residual,
            positions=anchor.points + anchor.point_rates @ delta,
            tangents=np.array(anchor.tangents).reshape(n_c, 3),
        )

    def _link_span(self, arc_lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc-length span [m] of the rigid link (or base stub) carrying each arc length."""
        joints = self.chain.joint_arc_lengths
        bounds = np.concatenate([[0.0], joints, [self.chain.catheter.length]])
        index = self.chain.link_index(arc_lengths) + 1
        return bounds[index], bounds[index + 1]


def _prior_holds(old: np.ndarray, new: np.ndarray, tangent: np.ndarray) -> bool:
    """Whether a prior linearized at force ``old`` holds at ``new`` (same lateral, nearly)."""
    old_axial, new_axial = float(old @ tangent), float(new @ tangent)
    lateral_old = max(math.sqrt(max(float(old @ old) - old_axial**2, 0.0)), AXIAL_PRIOR_FLOOR)
    lateral_new = max(math.sqrt(max(float(new @ new) - new_axial**2, 0.0)), AXIAL_PRIOR_FLOOR)
    return abs(lateral_new / lateral_old - 1.0) <= _PRIOR_TOLERANCE
