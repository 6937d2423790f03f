"""The contact simulator against references it does not share.

Beam theory, an elastica shooting written here, a spring wall, Coulomb stick and slip; and
its residuals and errors.

Set-up of the wall cases: Yaftian's catheter (40 mm, EI = 7.237e-4 N*m^2) bent toward +x by
its first tendon (a pure end moment M = T r along the whole length), with a rigid frictionless
plane x = x_wall + r (the catheter's surface, radius r, touches it when the centreline reaches
x_wall). Only the tip reaches the wall: the tendon bends the catheter monotonically toward it.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

from models import (
    ContactSimulator,
    Environment,
    ParameterError,
    Plane,
    PointLoad,
    Sphere,
    Tissue,
    Vessel,
    presets,
)

CATHETER = presets.yaftian()
L = CATHETER.length
EI = CATHETER.sections[0].bending_stiffness
R = 0.5 * CATHETER.outer_diameter
OFFSET = CATHETER.tendons[0].offset


def wall(x_wall: float, **kwargs) -> Plane:
    return Plane(point=[x_wall + R, 0.0, 0.0], normal=[-1.0, 0.0, 0.0], **kwargs)


def elastica_with_tip_force(moment: float, x_tip: float) -> tuple[float, np.ndarray]:
    """Tip force of a clamped planar elastica bent by an end moment, with its tip held at x_tip.

    Returns the force F (pushing the tip toward -x) and the shape (x, z) at 201 points.
    theta(s) from the z axis toward x; the internal moment at s is M - F (z_L - z(s)).
    """

    def shoot(unknowns: np.ndarray):  # noqa: ANN202
        force, z_tip = unknowns

        def rhs(_s, y):  # noqa: ANN001, ANN202
            theta, x, z = y
            return [(moment - force * (z_tip - z)) / EI, np.sin(theta), np.cos(theta)]

        solution = solve_ivp(
            rhs, (0.0, L), [0.0, 0.0, 0.0], rtol=1e-12, atol=1e-14, dense_output=True
        )
        return solution

    def mismatch(unknowns: np.ndarray) -> list[float]:
        end = shoot(unknowns).y[:, -1]
        return [end[1] - x_tip, end[2] - unknowns[1]]

    guess = [3 * EI * max(moment * L**2 / (2 * EI) - x_tip, 0.0) / L**3, L]
    force, z_tip = fsolve(mismatch, guess, xtol=1e-13)
    s = np.linspace(0.0, L, 201)
    shape = shoot([force, z_tip]).sol(s)[1:].T
    return float(force), shape


def test_small_deflection_tip_force_is_linear_beam_theory():
    # Free tip deflection M L^2 / (2 EI) = 0.5 mm; the wall holds it at 0.25 mm, so the tip
    # force is 3 EI d / L^3 with d = 0.25 mm (linear theory; (d/L)^2 ~ 4e-5 of nonlinearity).
    moment = 2 * EI * 5e-4 / L**2
    x_wall = 2.5e-4
    sim = ContactSimulator(CATHETER, Environment([wall(x_wall)]), n_links=50)
    state = sim.solve([moment / OFFSET, 0.0])
    (contact,) = state.contacts
    expected = 3 * EI * (5e-4 - x_wall) / L**3
    assert contact.arc_length == pytest.approx(L)
    assert -contact.force[0] == pytest.approx(expected, rel=0.01)
    assert abs(state.equilibrium.tip_position[0] - x_wall) < 1e-9


def test_large_deflection_matches_an_elastica_shooting():
    moment = 2 * EI * 12e-3 / L**2  # free tip would deflect by ~11 mm (large: about 30 deg)
    x_wall = 6e-3
    force, shape = elastica_with_tip_force(moment, x_wall)
    sim = ContactSimulator(CATHETER, Environment([wall(x_wall)]), n_links=50)
    state = sim.solve([moment / OFFSET, 0.0])
    total = state.total_contact_force
    # 1 % of the force, 0.2 % of L in shape: the 50-link chain is second-order accurate.
    assert -total[0] == pytest.approx(force, rel=0.01)
    assert abs(total[2]) < 1e-6  # frictionless: the force is the wall's normal
    s = np.linspace(0.0, L, 201)
    positions = state.equilibrium.positions(s)
    assert np.max(np.abs(positions[:, [0, 2]] - shape)) < 2e-3 * L


@pytest.mark.parametrize("stiffness", [3000.0, 300.0])  # [N/m]
def test_spring_wall_force_is_stiffness_times_penetration(stiffness):
    moment = 2 * EI * 5e-4 / L**2
    x_wall = 2.5e-4
    sim = ContactSimulator(
        CATHETER, Environment([wall(x_wall, tissue=Tissue.linear(stiffness))]), n_links=50
    )
    state = sim.solve([moment / OFFSET, 0.0])
    for contact in state.contacts:  # a soft wall lets the body near the tip in too
        assert contact.penetration > 0
        force = np.linalg.norm(contact.force)
        assert force == pytest.approx(stiffness * contact.penetration, rel=1e-6)
    if stiffness == 3000.0:
        # Stiff enough that only the tip indents it: series springs, beam 3 EI / L^3 and
        # wall k, share the 0.25 mm the wall takes away.
        (contact,) = state.contacts
        beam = 3 * EI / L**3
        expected = 2.5e-4 * beam * stiffness / (beam + stiffness)
        assert np.linalg.norm(contact.force) == pytest.approx(expected, rel=0.01)


def test_friction_sticks_below_mu_slides_above_with_hysteresis():
    # The tendon presses the tip on the wall x = const (normal force N). Pressing, the tip
    # slid toward the base, so the wall's friction starts on the cone, +mu N along z; a load
    # of mu N along +z takes it back to zero, the tip sticking. A load along the wall in y
    # then grows: the tip sticks while it is below mu N, slides beyond, and friction holds
    # it where it slid to when the load is removed (hysteresis).
    mu = 0.3
    moment = 2 * EI * 2e-3 / L**2
    x_wall = 1e-3
    sim = ContactSimulator(CATHETER, Environment([wall(x_wall, friction_coefficient=mu)]), 50)
    pressed = sim.solve([moment / OFFSET, 0.0])
    (contact,) = pressed.contacts
    normal = -contact.force[0]
    assert contact.sliding and contact.force[2] == pytest.approx(mu * normal, rel=1e-6)
    previous = pressed.equilibrium.tip_position
    slid_to = None
    for ratio_z, ratio_y, sticks in [
        (1.0, 0.0, True),
        (1.0, 0.5, True),
        (1.0, 0.9, True),
        (1.0, 1.3, False),
        (1.0, 0.5, True),
        (1.0, 0.0, True),
    ]:
        load = PointLoad(L, [0.0, ratio_y * mu * normal, ratio_z * mu * normal])
        state = sim.solve([moment / OFFSET, 0.0], loads=[load])
        assert state.cone < 1e-9 and state.complementarity < 1e-9
        (contact,) = state.contacts
        friction = np.hypot(contact.force[1], contact.force[2])
        tip = state.equilibrium.tip_position
        assert contact.sliding == (not sticks), (ratio_y, friction / (mu * normal))
        if sticks:
            assert friction < mu * -contact.force[0] * (1 - 1e-6)
            assert np.max(np.abs(tip - previous)) < 1e-9  # stuck: the tip does not move
        else:
            assert friction == pytest.approx(mu * -contact.force[0], rel=1e-6)
            assert tip[1] - previous[1] > 1e-5  # slides along the load, by > 10 um
            slid_to = tip
        previous = tip
    # Unloaded, the tip stays where it slid to (hysteresis), 10 um and more from where it
    # was pressed.
    assert slid_to is not None and np.max(np.abs(previous - slid_to)) < 1e-9
    assert previous[1] - pressed.equilibrium.tip_position[1] > 1e-5


@pytest.mark.parametrize("seed", range(6))
def test_residuals_below_tolerance_over_random_configurations(seed):
    rng = np.random.default_rng(seed)
    normal = np.array([-1.0, rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)])
    normal /= np.linalg.norm(normal)
    # The straight catheter starts clear of the wall: its distance, linear along it, is at
    # least R + clearance at both ends.
    clearance = rng.uniform(1e-3, 4e-3)
    z0 = 0.8 * L
    ends = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, L]])
    x0 = max((R + clearance - (e - [0.0, 0.0, z0]) @ normal) / -normal[0] for e in ends)
    point = np.array([x0, 0.0, z0])
    obstacles = [Plane(point, normal, friction_coefficient=rng.uniform(0.0, 0.4))]
    sim = ContactSimulator(CATHETER, Environment(obstacles), n_links=30)
    for tension in np.linspace(0.5, 3.0, 4) * rng.uniform(0.8, 1.2):
        state = sim.solve([tension, 0.0])
        assert state.converged
        assert state.complementarity < 1e-9, state.complementarity
        assert state.cone < 1e-9, state.cone
        distances = obstacles[0].query(state.equilibrium.positions(np.linspace(0, L, 81))).distance
        assert np.all(distances > R - 1e-6)  # the tube stays out of the wall (between samples too)


def test_insertion_moves_the_tip_continuously():
    sim = ContactSimulator(CATHETER, Environment([]), n_links=40, insertion_range=(0.0, 0.01))
    tips = [
        sim.solve([0.6, 0.0], insertion=d).equilibrium.tip_position
        for d in np.linspace(0.0, 0.01, 41)
    ]
    steps = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    assert np.max(steps) < 3 * np.median(steps)  # no jump as joints leave the introducer
    free = sim.solve([0.0, 0.0], insertion=0.01).equilibrium
    assert free.tip_position[2] == pytest.approx(L + 0.01)


def test_bad_inputs_say_what_is_wrong():
    sim = ContactSimulator(CATHETER, Environment([]), n_links=20, insertion_range=(0.0, 0.01))
    with pytest.raises(ParameterError, match="insertion"):
        sim.solve([0.1, 0.0], insertion=0.02)
    with pytest.raises(ParameterError, match="insertion_range"):
        ContactSimulator(CATHETER, Environment([]), insertion_range=(0.01, 0.0))
    inside = Environment([Sphere(center=[0.0, 0.0, 0.02], radius=5e-3)])
    with pytest.raises(ParameterError, match="obstacle"):
        ContactSimulator(CATHETER, inside, n_links=20).solve([0.0, 0.0])


def test_insertion_into_a_bent_vessel_follows_the_wall():
    # Straight for 30 mm, then a 90 degree bend of radius 12 mm; the catheter (radius 1.5 mm)
    # runs in a 3 mm lumen. Pushed 10 mm in, its tip meets the bend's outer wall and must
    # slide along it: body and tip contacts, the contact forces turning with the wall.
    straight = np.column_stack([np.zeros(7), np.zeros(7), np.linspace(-0.01, 0.02, 7)])
    angles = np.linspace(0.0, np.pi / 2, 12)[1:]
    arc = np.column_stack(
        [0.012 * (1 - np.cos(angles)), np.zeros(11), 0.02 + 0.012 * np.sin(angles)]
    )
    vessel = Vessel(np.vstack([straight, arc]), radius=3e-3, friction_coefficient=0.1)
    sim = ContactSimulator(
        CATHETER, Environment([vessel]), n_links=40, insertion_range=(-0.02, 0.01)
    )
    for insertion in np.linspace(-0.02, -0.005, 31):
        state = sim.solve([0.0, 0.0], insertion=insertion)
        assert state.complementarity < 1e-9 and state.cone < 1e-9
        s = np.linspace(0.0, state.equilibrium.free_length, 60)
        inside = vessel.query(state.equilibrium.positions(s)).distance
        # The tube stays in the lumen; between two sample points 0.6 mm apart a straight link
        # may cut the curved wall by its sagitta, h^2 / (8 * 3 mm) ~ 2e-5 m at most.
        assert np.all(inside > R - 2e-5)
    assert len(state.contacts) >= 2
    assert state.equilibrium.tip_position[0] > 5e-3  # turned into the bend


def test_a_large_step_into_a_curved_wall_is_taken_in_pieces():
    # Back's soft catheter bent inside an atrium (a 20 mm sphere seen from inside, mu = 0.1)
    # and pushed 1.75 mm per call: the first step that reaches the wall starts 1.7 mm inside
    # it; the simulator gets there in sub-steps from the previous state.
    catheter = presets.back2016()
    low = 0.015 - catheter.length
    atrium = Sphere([0.0, 0.0, 0.012], 0.02, inside=True, friction_coefficient=0.1)
    sim = ContactSimulator(catheter, Environment([atrium]), 50, insertion_range=(low, 0.0))
    for k in range(12):
        u = k / 20
        state = sim.solve([min(1.0, 2 * u) * 0.8, 0.0, 0.0, 0.0], insertion=low * (1 - u))
        assert state.complementarity < 1e-9 and state.cone < 1e-9
    assert state.contacts
    tip = state.equilibrium.tip_position
    assert np.linalg.norm(tip - [0.0, 0.0, 0.012]) <= 0.02 - 0.5 * catheter.outer_diameter + 1e-6
