r"""Tendon mechanics of the PRB chain: path lengths, tensions with channel friction, and forces.

Path length. A tendon runs in a channel at body-frame offset :math:`r(s)` from the backbone.
For a Kirchhoff rod its path length is :math:`\ell = \int |e_3 + u \times r + r'|\, ds`, with
:math:`r' = \omega\, e_3 \times r` for a helical channel of angle rate :math:`\omega`. On segment
:math:`k` of the chain the curvature is :math:`u = \psi_k / h_k` (:mod:`models.strain`), so

.. math::

    \ell_k(\psi_k) = \left| h_k e_3 + \psi_k \times r_k + h_k \omega_k\, e_3 \times r_k \right|,

exact for a segment of constant curvature. The tendon's generalized force follows from virtual
work, :math:`\tau_T = -\sum_k T_k (\partial \ell_k / \partial q)^T`: pulling a tendon shortens
its side, so the tendon at angle 0 bends the catheter toward +x.

Friction. With a channel friction coefficient :math:`\mu` the tension decays from the proximal
end, where it is measured, by the capstan law :math:`dT/ds = -\mu |\kappa_t| T` with
:math:`\kappa_t` the curvature of the tendon path (the same model as Back et al. 2016, Eq. 11-12,
for a tendon being pulled). Per segment, with the turning angle
:math:`w_k = \sqrt{|\psi_{k,xy}|^2 + (h_k |r_k| \omega_k^2)^2}` (bending plus the helix's own
curvature) accumulated to the segment midpoint,

.. math::

    T_k = T_0 \exp\Bigl(-\mu \bigl(\textstyle\sum_{i<k} w_i + w_k / 2\bigr)\Bigr).

This assumes the tendon slides proximally (being pulled, the usual case when steering); when a
tendon is released friction acts the other way, which this model does not represent.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .chain import PRBChain

__all__ = ["TendonRouting", "TendonState", "tendon_lengths", "tendon_state"]

#: Smoothing of |psi| in the friction wrap angle [rad]: keeps the tangent defined at a straight
#: joint; 1e-9 rad changes the wrap angle of a 50-joint chain by < 1e-7 rad.
_WRAP_EPS = 1e-9


@dataclass
class TendonState:
    r"""Tendon quantities at one configuration (all tendons, all segments).

    Attributes:
        lengths: Segment path lengths :math:`\ell_{jk}`, (n_tendons, n_links) [m]; 0 where the
            tendon does not run.
        gradients: :math:`\partial \ell_{jk} / \partial \psi_k`, (n_tendons, n_links, 3) [m].
        hessians: :math:`\partial^2 \ell_{jk} / \partial \psi_k^2`, (n_tendons, n_links, 3, 3)
            [m], or ``None``.
        attenuation: :math:`T_{jk} / T_{j0}`, (n_tendons, n_links) [-]; 0 where the tendon does
            not run.
        wrap_gradients: :math:`\partial w_k / \partial \psi_k`, (n_tendons, n_links, 3) [-],
            or ``None`` when no tendon has friction.
        axial: :math:`\beta = h + \rho \cdot \psi`, each segment's extent along the link
            axis, (n_tendons, n_links) [m]: it reaches 0 when a joint bends by h / |r|.
    """

    lengths: np.ndarray
    gradients: np.ndarray
    hessians: np.ndarray | None
    attenuation: np.ndarray
    wrap_gradients: np.ndarray | None
    axial: np.ndarray | None = None


class TendonRouting:
    """What the tendon state needs of a chain that does not depend on the configuration.

    Built once per chain (the statics assembler keeps one): the channel offsets rotated by a
    quarter turn, their squares and products, the helix terms and the mask.

    Args:
        chain: The PRB chain (routing tables).
    """

    def __init__(self, chain: PRBChain) -> None:
        h = chain.segment_lengths
        offsets = chain.tendon_offsets
        self.segment_lengths = h
        self.rho_x, self.rho_y = offsets[..., 1], -offsets[..., 0]
        self.offset_squares = chain.tendon_offset_squares
        self.helix = chain.tendon_angle_rates * h
        self.mask = chain.tendon_mask
        #: (rho rho^T + |r|^2 e3 e3^T), the constant part of the length Hessian times l,
        #: (n_tendons, n_links, 3, 3) [m^2].
        self.outer = np.zeros((*self.mask.shape, 3, 3))
        self.outer[..., 0, 0] = self.rho_x * self.rho_x
        self.outer[..., 0, 1] = self.outer[..., 1, 0] = self.rho_x * self.rho_y
        self.outer[..., 1, 1] = self.rho_y * self.rho_y
        self.outer[..., 2, 2] = self.offset_squares
        self.friction = chain.tendon_friction
        self.has_friction = bool(np.any(self.friction > 0.0))
        # Curvature of a helical channel on a straight catheter, times h: its own turning.
        helix_bend = h * np.sqrt(self.offset_squares) * chain.tendon_angle_rates**2
        self.helix_bend_squares = helix_bend**2  # [rad^2]

    def state(self, psi: np.ndarray, second_order: bool = True) -> TendonState:
        """The tendon state at the joint strains ``psi`` (:func:`tendon_state`)."""
        rho_x, rho_y, r_sq, mask = self.rho_x, self.rho_y, self.offset_squares, self.mask
        psi_x, psi_y = psi[:, 0], psi[:, 1]
        beta = self.segment_lengths + rho_x * psi_x + rho_y * psi_y  # (nt, n)
        tau = psi[:, 2] + self.helix
        length = np.sqrt(beta * beta + tau * tau * r_sq)
        inv = mask / length
        gradients = np.empty((*length.shape, 3))
        beta_inv = beta * inv
        np.multiply(beta_inv, rho_x, out=gradients[..., 0])
        np.multiply(beta_inv, rho_y, out=gradients[..., 1])
        np.multiply(tau * inv, r_sq, out=gradients[..., 2])
        hessians = None
        if second_order:
            # (rho rho^T + |r|^2 e3 e3^T) / l - g g^T / l with g the gradient.
            inv_blocks = inv[..., None, None]
            hessians = self.outer * inv_blocks
            products = gradients[..., :, None] * gradients[..., None, :]
            products *= inv_blocks
            hessians -= products
        wrap_gradients = None
        if self.has_friction:
            wrap_norm = np.sqrt(psi_x**2 + psi_y**2 + self.helix_bend_squares + _WRAP_EPS**2)
            wrap = (wrap_norm - _WRAP_EPS) * mask
            wrap_gradients = np.zeros_like(gradients)
            np.multiply(psi_x / wrap_norm, mask, out=wrap_gradients[..., 0])
            np.multiply(psi_y / wrap_norm, mask, out=wrap_gradients[..., 1])
            accumulated = np.cumsum(wrap, axis=1) - 0.5 * wrap
            attenuation = np.exp(-self.friction[:, None] * accumulated) * mask
        else:
            attenuation = mask
        return TendonState(length * mask, gradients, hessians, attenuation, wrap_gradients, beta)


def tendon_state(chain: PRBChain, psi: np.ndarray, second_order: bool = True) -> TendonState:
    r"""Evaluate tendon path lengths, their derivatives and the friction attenuation.

    With :math:`r = (r_x, r_y, 0)`, :math:`\rho = (r_y, -r_x, 0)`, the segment vector is
    :math:`v = \beta e_3 + \tau\, e_3 \times r` with :math:`\beta = h + \rho \cdot \psi`
    and :math:`\tau = \psi_z + h \omega`, so :math:`\ell = \sqrt{\beta^2 + \tau^2 |r|^2}`,
    :math:`\partial \ell / \partial \psi = (\beta \rho + \tau |r|^2 e_3) / \ell`.

    Args:
        chain: The PRB chain (routing tables).
        psi: Joint strains, shape (n_links, 3) [rad].
        second_order: Also compute the Hessians of the path lengths.
    """
    return TendonRouting(chain).state(psi, second_order)


def tendon_lengths(chain: PRBChain, psi: np.ndarray) -> np.ndarray:
    """Total path length of each tendon from the base to its anchor, (n_tendons,) [m]."""
    return tendon_state(chain, psi, second_order=False).lengths.sum(axis=1)
