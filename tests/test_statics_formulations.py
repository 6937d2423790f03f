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

from models import PointLoad, StaticsSolver, Tendon, presets
from models.kinematics import chain_frames, cross, hat
from models.residual import Assembler, _lower_triangle, _tendon_clearance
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


def previous_load_terms(chain, axes, frames, problem, tangent):
    """models.residual.Assembler._load_terms as it was."""
    n, d = chain.n_links, chain.dof_per_joint
    order = problem.order
    link = problem.load_links[order]
    rotation = frames.rotations[link]
    points = frames.origins[link] + problem.load_along[order, None] * rotation[:, :, 2]
    forces, couples = problem.forces[order], problem.couples[order]
    follower = problem.follower[order]
    if problem.has_follower:
        turned = np.einsum("nij,nj->ni", rotation, forces)
        forces = np.where(follower[:, None], turned, forces)
        turned = np.einsum("nij,nj->ni", rotation, couples)
        couples = np.where(follower[:, None], turned, couples)
    counts = problem.count_distal

    def distal(values: np.ndarray) -> np.ndarray:
        """Sums over the loads on links >= k, for every block k: (n, ...)."""
        cumulative = np.zeros((len(values) + 1, *values.shape[1:]))
        np.cumsum(values, axis=0, out=cumulative[1:])
        return cumulative[counts]

    columns = [forces, cross(points, forces) + couples]
    if tangent:
        outer = (points[:, :, None] * forces[:, None, :]).reshape(-1, 9)  # p f^T
        columns += [outer, couples]
        if problem.has_follower:  # the same sums over the follower loads alone
            follow = follower[:, None]
            columns += [np.where(follow, outer, 0.0), np.where(follow, forces, 0.0)]
            columns.append(np.where(follow, couples, 0.0))
    sums = distal(np.concatenate(columns, axis=1))
    force_sum, moment_sum = sums[:, 0:3], sums[:, 3:6]
    # tau = a . (moment about the origin) + (o x a) . F = a . (moment about the joint).
    origins = frames.origins
    tau = np.einsum("kdc,kc->kd", axes, moment_sum - cross(origins, force_sum)).reshape(-1)
    if not tangent:
        return tau, None
    outer_all = sums[:, 6:15].reshape(n, 3, 3)
    couple_all = sums[:, 15:18]
    # X, Y and Z of the module docstring are linear in the axes with one 3x3 map per block,
    # in row form v -> v @ M: (G - tr G I) v is v @ (G^T - tr G I), (o x v) x F is
    # v @ ((o . F) I - F o^T) and v x c is v @ hat(c). Built per block (n of them), then
    # one product with the axes, instead of per-coordinate cross products.
    dead = outer_all.transpose(0, 2, 1) - force_sum[:, :, None] * origins[:, None, :]
    diagonal = np.einsum("kc,kc->k", origins, force_sum) - np.trace(outer_all, axis1=1, axis2=2)
    dead.reshape(n, 9)[:, ::4] += diagonal[:, None]
    if problem.has_follower:
        outer_follow = sums[:, 18:27].reshape(n, 3, 3)
        force_follow, couple_follow = sums[:, 27:30], sums[:, 30:33]
        trace_follow = np.trace(outer_follow, axis1=1, axis2=2)
        # X over the dead loads only: all loads less the followers.
        map_x = dead - outer_follow.transpose(0, 2, 1)
        map_x += force_follow[:, :, None] * origins[:, None, :]
        map_x += hat(couple_all - couple_follow)
        shift = trace_follow - np.einsum("kc,kc->k", origins, force_follow)
        map_x.reshape(n, 9)[:, ::4] += shift[:, None]
        map_y = dead - outer_follow
        map_y += hat(couple_follow)
        map_y.reshape(n, 9)[:, ::4] += trace_follow[:, None]
        X, Y, Z = axes @ map_x, axes @ map_y, axes @ hat(force_follow)
        moments = cross(origins[:, None], axes)  # o x a, (n, d, 3)
    elif problem.has_couples:
        X, Y, Z = axes @ (dead + hat(couple_all)), axes @ dead, None
        moments = None
    else:  # point forces alone (contacts, gravity): X = Y
        X = Y = axes @ dead
        Z = moments = None
    # Within one joint block the coordinates are ordered: lower triangle from X, strict
    # upper from Y and Z.
    axes_t = axes.transpose(0, 2, 1)
    lower = X @ axes_t
    # With X = Y the strict upper part is the transpose of the lower one's (the same sums).
    upper = lower.transpose(0, 2, 1) if X is Y else axes @ Y.transpose(0, 2, 1)
    if Z is not None:
        upper += moments @ Z.transpose(0, 2, 1)
    within = np.where(_lower_triangle(d), lower, upper)
    return tau, (X, Y, Z, axes, moments, within)


def previous_clearance(chain, axial):
    """models.residual._tendon_clearance as it was."""
    ratio = np.where(chain.tendon_crosses, axial / chain.segment_lengths, np.inf)
    return min(float(ratio.min()), 1.0)


LOADS = {
    "dead_forces": [
        PointLoad(0.021, force=[0.03, -0.01, 0.02]),
        PointLoad(0.06, force=[0, 0.02, 0]),
    ],
    "couples": [PointLoad(0.033, force=[0.01, 0, 0], moment=[1e-3, 0, -2e-3])],
    "followers": [
        PointLoad(0.05, force=[0.0, 0.1, -0.1], moment=[0, 1e-3, 0], follower=True),
        PointLoad(0.0237, force=[0.05, -0.1, 0.02]),
    ],
}


@pytest.mark.parametrize("gravity", [None, [0.0, -9.81, 0.0]])
@pytest.mark.parametrize("loads", list(LOADS))
@pytest.mark.parametrize("name", ["two_section_no_torsion", "helical_friction"])
def test_load_terms_as_before(name, loads, gravity, two_section_catheter):
    chain = CHAINS[name](two_section_catheter)
    problem = StaticsSolver(chain).problem(
        [0.3, 0.2][: chain.catheter.n_tendons], LOADS[loads], gravity
    )
    assembler = Assembler(chain)
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = rng.normal(scale=PSI_SCALE, size=chain.nv)
        axes, frames = chain_frames(chain, q)
        for tangent in (True, False):
            tau, generators = assembler._load_terms(axes, frames, problem, tangent)
            tau_0, generators_0 = previous_load_terms(chain, axes, frames, problem, tangent)
            np.testing.assert_array_equal(tau, tau_0, err_msg=f"{name}, {loads}: tau")
            if not tangent:
                assert generators is None and generators_0 is None
                continue
            for what, value, value_0 in zip("XYZamw", generators, generators_0, strict=True):
                if value_0 is None:
                    assert value is None, what
                else:
                    np.testing.assert_array_equal(
                        value, value_0, err_msg=f"{name}, {loads}: {what}"
                    )


@pytest.mark.parametrize("name", list(CHAINS))
def test_tendon_clearance_as_before(name, two_section_catheter):
    chain = CHAINS[name](two_section_catheter)
    rng = np.random.default_rng(2)
    for scale in (PSI_SCALE, 0.5):  # bent hard: some segments near the end of their range
        psi = rng.normal(scale=scale, size=(chain.n_links, 3))
        axial = tendon_state(chain, psi).axial
        assert _tendon_clearance(chain, axial) == previous_clearance(chain, axial)
