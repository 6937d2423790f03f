"""Faster formulations of the statics terms against the ones they replaced.

The tendon state and the load terms of :mod:`models.residual` were rewritten for speed (constants
per chain computed once, fewer temporaries). The previous formulations are kept here, written
out as they were, and both are evaluated at seeded random configurations and loads: the same
floating-point operations in the same order give the same numbers to the bit; where an order
changed, the results agree to rounding (tolerances below).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from models import Tendon, presets
from models.tendons import _WRAP_EPS, TendonRouting, tendon_state

#: Joint strains of the random configurations [rad]: a strongly bent but realistic chain.
PSI_SCALE = 0.05


def previous_tendon_state(chain, psi, second_order=True):
    """models.tendons.tendon_state as it was (every chain constant computed per call)."""
    h = chain.segment_lengths
    rho_x, rho_y = chain.tendon_offsets[..., 1], -chain.tendon_offsets[..., 0]
    r_sq = chain.tendon_offset_squares
    helix = chain.tendon_angle_rates * h
    mask = chain.tendon_mask
    beta = h + rho_x * psi[:, 0] + rho_y * psi[:, 1]
    tau = psi[:, 2] + helix
    length = np.sqrt(beta * beta + tau * tau * r_sq)
    inv = mask / length
    gradients = np.empty((*length.shape, 3))
    beta_inv = beta * inv
    np.multiply(beta_inv, rho_x, out=gradients[..., 0])
    np.multiply(beta_inv, rho_y, out=gradients[..., 1])
    np.multiply(tau * inv, r_sq, out=gradients[..., 2])
    hessians = None
    if second_order:
        hessians = -gradients[..., :, None] * gradients[..., None, :] * inv[..., None, None]
        hessians[..., 0, 0] += rho_x * rho_x * inv
        hessians[..., 0, 1] += rho_x * rho_y * inv
        hessians[..., 1, 0] += rho_x * rho_y * inv
        hessians[..., 1, 1] += rho_y * rho_y * inv
        hessians[..., 2, 2] += r_sq * inv
    mu = chain.tendon_friction
    wrap_gradients = None
    if np.any(mu > 0.0):
        helix_bend = h * np.sqrt(r_sq) * chain.tendon_angle_rates**2
        wrap_norm = np.sqrt(psi[:, 0] ** 2 + psi[:, 1] ** 2 + helix_bend**2 + _WRAP_EPS**2)
        wrap = (wrap_norm - _WRAP_EPS) * mask
        wrap_gradients = np.zeros_like(gradients)
        wrap_gradients[..., 0] = psi[:, 0] / wrap_norm * mask
        wrap_gradients[..., 1] = psi[:, 1] / wrap_norm * mask
        accumulated = np.cumsum(wrap, axis=1) - 0.5 * wrap
        attenuation = np.exp(-mu[:, None] * accumulated) * mask
    else:
        attenuation = mask
    return length * mask, gradients, hessians, attenuation, wrap_gradients, beta


def helical_friction(catheter):
    """Channel friction on both tendons, one of them helical."""
    return replace(
        catheter,
        tendons=(
            Tendon(1.2e-3, 0.3, friction_coefficient=0.2),
            Tendon(1.2e-3, 2.2, anchor=0.045, friction_coefficient=0.1, helix_pitch=0.03),
        ),
    )


CHAINS = {
    "yaftian": lambda cat: presets.yaftian().discretize(50),
    "two_section_no_torsion": lambda cat: cat.discretize(23, torsion=False),
    "helical_friction": lambda cat: helical_friction(cat).discretize(31),
    "helical_friction_no_torsion": lambda cat: helical_friction(cat).discretize(17, torsion=False),
}


@pytest.mark.parametrize("second_order", [True, False])
@pytest.mark.parametrize("name", list(CHAINS))
def test_tendon_state_as_before(name, second_order, two_section_catheter):
    chain = CHAINS[name](two_section_catheter)
    routing = TendonRouting(chain)
    rng = np.random.default_rng(11)
    fields = ("lengths", "gradients", "hessians", "attenuation", "wrap_gradients", "axial")
    for _ in range(5):
        psi = rng.normal(scale=PSI_SCALE, size=(chain.n_links, 3))
        if not chain.torsion:
            psi[:, 2] = rng.normal(scale=1e-3, size=chain.n_links)  # the strain's coupling
        expected = previous_tendon_state(chain, psi, second_order)
        for state in (routing.state(psi, second_order), tendon_state(chain, psi, second_order)):
            for field, value in zip(fields, expected, strict=True):
                actual = getattr(state, field)
                if value is None:
                    assert actual is None, field
                else:
                    # The same operations in the same order: equal to the bit.
                    np.testing.assert_array_equal(actual, value, err_msg=f"{name}: {field}")


def test_link_points_without_the_base_stub_as_with_it():
    # LinkFrames.points skips the masking when no point lies on the base stub; with one
    # stub point among them the masked path gives every other row the same bits.
    from models import Configuration

    chain = presets.yaftian().discretize(40)
    rng = np.random.default_rng(5)
    frames = Configuration(chain, rng.normal(scale=0.05, size=chain.nv)).frames
    s = np.sort(rng.uniform(chain.joint_arc_lengths[0], chain.catheter.length, 30))
    fast, link = frames.points(chain, s)
    assert link.min() >= 0
    masked, masked_link = frames.points(chain, np.append(0.0, s))
    assert masked_link[0] == -1
    np.testing.assert_array_equal(masked[1:], fast)
    np.testing.assert_array_equal(masked_link[1:], link)
    np.testing.assert_array_equal(masked[0], [0.0, 0.0, 0.0])
