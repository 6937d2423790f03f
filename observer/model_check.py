"""The true model at a streaming fit: one CasADi function per contact count and sensor layout.

A fit on a reused linearization is checked a posteriori against the true model at its
parameters: the equilibrium residual and the kinematics, one CasADi function of
:class:`models.SymbolicChain`, evaluated through :class:`observer.buffered.BufferedFunction`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from models import PRBChain, SymbolicChain

from .anchor import Anchor, Truth
from .buffered import BufferedFunction
from .layout import ParameterLayout
from .measurement import MeasurementModel

__all__ = ["ModelCheck"]

#: Check functions kept built [-] (one per number of contacts and sensor layout).
_FUNCTIONS = 32


class ModelCheck:
    """Evaluates the true model (equilibrium residual, predictions, contact frames).

    Args:
        chain: The observer's PRB chain.
        gravity: Gravity in the base frame (3,) [m/s^2], or ``None``.
    """

    def __init__(self, chain: PRBChain, gravity: np.ndarray | None) -> None:
        self.chain = chain
        self.gravity = gravity
        self.symbolic: SymbolicChain | None = None  # built with the first function
        self._functions: dict[tuple[int, bytes], BufferedFunction] = {}

    def function(self, model: MeasurementModel, n_contacts: int) -> BufferedFunction:
        """CasADi function (q, T, forces, arc lengths, links) -> the true model's numbers, kept.

        Its outputs: the equilibrium residual, the predictions (input of
        :meth:`MeasurementModel.values_from`), and the contacts' points and tangents. The
        contacts' links are an input (:meth:`models.SymbolicChain.selected_residual_function`),
        so there is one function per number of contacts and measurement layout: a contact
        that moves to another link needs no new one (a build takes about 0.1 s).
        """
        key = (n_contacts, model.structure)
        function = self._functions.get(key)
        if function is None:
            function = self._build(model, n_contacts)
            self._functions[key] = function
            while len(self._functions) > _FUNCTIONS:  # the oldest goes
                self._functions.pop(next(iter(self._functions)))
        return function

    def built(self, model: MeasurementModel, n_contacts: int) -> bool:
        """Whether the function for this contact count and sensor layout is built already."""
        return (n_contacts, model.structure) in self._functions

    def _build(self, model: MeasurementModel, n_contacts: int) -> BufferedFunction:
        if self.symbolic is None:
            self.symbolic = SymbolicChain(self.chain)
        sym = self.symbolic
        q = ca.SX.sym("q", self.chain.nv)
        tensions = ca.SX.sym("T", self.chain.catheter.n_tendons)
        forces = ca.SX.sym("f", 3, n_contacts)
        s = ca.SX.sym("s", n_contacts)
        links = ca.SX.sym("links", self.chain.n_links + 1, n_contacts)
        selected = sym.selected_residual_function(n_contacts, gravity=self.gravity)
        residual, points, tangents = selected(q, tensions, forces, s, links)
        predictions = model.prediction_function(sym)(q)
        # One flat expression graph; common subexpressions (the link frames, shared by the
        # residual and the predictions) are evaluated once.
        return BufferedFunction(
            [q, tensions, forces, s, links], [residual, predictions, tangents, points], "check"
        )

    def truth(
        self, model: MeasurementModel, anchor: Anchor, theta: np.ndarray, q: np.ndarray
    ) -> Truth | None:
        """The true model at parameters ``theta``, from the affine model's joint angles ``q``.

        The equilibrium residual r of ``q`` gives the correction dq = -H^-1 r (the anchor's
        factorization) and the predictions h(q) + C dq follow from the kinematics: the true
        model to second order in the correction. ``None`` where it cannot be evaluated.
        """
        layout = ParameterLayout.of(theta, self.chain.catheter.n_tendons)
        n_c = layout.n_contacts
        forces, arc_lengths, tensions = layout.unpack(theta)
        function = self.function(model, n_c)
        # The links carrying the contacts, one-hot (row 0: the base stub).
        links = np.zeros((self.chain.n_links + 1, n_c))
        links[self.chain.link_index(np.asarray(arc_lengths)) + 1, np.arange(n_c)] = 1.0
        out = function(q, tensions, np.ravel(forces), arc_lengths, links)
        if out is None:
            return None
        r, raw, tangents, points = out
        h_q = model.values_from(raw)
        try:
            dq = anchor.factor.solve(-r)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(dq)) or not np.all(np.isfinite(h_q)):
            return None
        rows = model.rotation_rows
        rotation = raw[-9:].reshape(3, 3, order="F") if len(rows) else anchor.tip_rotation
        return Truth(
            theta=theta,
            h=h_q,
            dq=dq,
            q=q.copy(),
            tip_rotation=rotation,
            tangents=tangents.reshape(n_c, 3),
            points=points.reshape(n_c, 3),
        )
