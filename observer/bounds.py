r"""Cramer-Rao bounds of the contact forces: what a sensor layout can resolve at best.

At the true state (tensions :math:`T`, contacts :math:`(s_c, f_c)`, the equilibrium :math:`q`
of the observer's PRB chain), the weighted residual of the data and of the tension prior is
linearized in the parameters, :math:`e_0 + S \Delta\theta`
(:class:`observer.linearization.Linearizer`, with no axial prior and no cone). Its Fisher
information is :math:`F = S^T S`, and no unbiased estimator of the forces has a covariance
below the force block of :math:`F^{-1}` (Kay 1993, Fundamentals of Statistical Signal
Processing, Eq. 3.20; the Gauss-Newton normal matrix of the observer is the same
:math:`F` at its estimate). The other parameters (tensions, and locations unless known) are
nuisance parameters: they are estimated too, and their uncertainty is in the bound. Friction
cones and priors may beat it (they are information the bound leaves out).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from models import ModelError, PointLoad, StaticsSolver

from .axial_memory import AxialMemory
from .axial_prior import AxialPrior
from .cones import Cones
from .contact_observer import ContactObserver
from .exceptions import InputError, ObserverError
from .linearization import Linearizer
from .measurement import ShapeMeasurement

__all__ = ["cramer_rao_bound"]


def cramer_rao_bound(
    observer: ContactObserver,
    tensions: np.ndarray | Sequence[float],
    shape: ShapeMeasurement,
    contacts: Sequence[tuple[float, np.ndarray]],
    tension_std: float | np.ndarray | None = None,
    locations_known: bool = True,
) -> list[np.ndarray]:
    """Cramer-Rao bound of each contact's force for the sensors of ``shape``.

    Args:
        observer: The observer whose chain, gravity and measurement model are used.
        tensions: True proximal tensions (n_tendons,) [N] (also where the default tension
            noise is evaluated).
        shape: The sensor layout and noise (its readings are not used: the bound depends on
            the true state only).
        contacts: True contacts, (arc length [m], force in the base frame (3,) [N]) each.
        tension_std: Tension noise [N], as for :meth:`ContactObserver.estimate`.
        locations_known: Whether the contact locations are known; otherwise they are
            estimated too, and their uncertainty widens the forces' bound.

    Returns:
        Per contact, the (3, 3) lower bound of its force covariance [N^2].

    Raises:
        InputError: On invalid inputs, or contacts off the catheter.
        ObserverError: If the true state has no equilibrium or a singular Fisher information.
    """
    # The facade's checks and measurement model.
    frame = observer._frame(np.asarray(tensions, dtype=float), shape, tension_std)
    length = observer.catheter.length
    arc_lengths = [float(s) for s, _ in contacts]
    forces = [np.asarray(f, dtype=float).reshape(3) for _, f in contacts]
    if not all(0.0 < s <= length for s in arc_lengths):
        raise InputError(f"contacts: arc lengths must be in (0, {length}] m, got {arc_lengths}")
    chain = observer.chain
    gravity = observer.settings.gravity
    try:
        equilibrium = StaticsSolver(chain).solve(
            frame.tensions,
            [PointLoad(s, f) for s, f in zip(arc_lengths, forces, strict=True)],
            gravity=gravity,
        )
    except ModelError as error:
        raise ObserverError(
            f"cramer_rao_bound: no equilibrium at the true state: {error}"
        ) from error
    # Its own cones: a prior opens and closes the cap of the cones it is given, and the
    # observer's stream must go on with its own hypothesis at the tip.
    cones = observer._cones
    no_prior = AxialPrior(
        False,
        Cones(cones.friction_coefficient, cones.surfaces, cones.length),
        AxialMemory(0.0, 1.0, 0.0),
    )
    linearizer = Linearizer(chain, gravity, locations_known, no_prior)
    lin = linearizer.linearize(frame, equilibrium.q, frame.tensions, arc_lengths, forces)
    if lin is None:
        raise ObserverError("cramer_rao_bound: the statics cannot be linearized at the true state")
    layout = lin.layout
    keep = np.ones(layout.size, dtype=bool)
    if locations_known:
        keep[layout.locations] = False
    information = lin.S[:, keep].T @ lin.S[:, keep]
    try:
        inverse = np.linalg.inv(information)
    except np.linalg.LinAlgError as error:
        raise ObserverError("cramer_rao_bound: the Fisher information is singular") from error
    index = np.flatnonzero(keep)
    bounds = []
    for c in range(layout.n_contacts):
        rows = np.searchsorted(index, np.arange(layout.force(c).start, layout.force(c).stop))
        bounds.append(inverse[np.ix_(rows, rows)])
    return bounds
