"""Roll with contacts: the simulator's roll actuator against two symmetries of the physics.

Roll turns the whole catheter about the base axis. Two facts that do not depend on how the
simulator implements it:

- A catheter whose four tendons sit at quarter turns, rolled by a quarter turn, is the
  unrolled catheter with its tensions moved one channel on: the same shape and contact forces
  in the same walls, through the tendon routing instead of the roll.
- Rolling the catheter inside an environment is rolling the environment the other way about
  the same axis and turning the result back: shapes, contact forces and normals turn with it,
  arc lengths and stick/slip states do not change, along a path-dependent history with
  friction and insertion.
"""

from __future__ import annotations

import numpy as np
import pytest

from models import ContactSimulator, Environment, Plane, Sphere, presets
from models.simulation_state import rotation_z

QUARTER = np.pi / 2


def _shape_distance(a, b, turn=np.eye(3)):
    """Largest distance between two states' backbones, the second turned by ``turn`` [m]."""
    s = np.linspace(0.0, a.equilibrium.free_length, 11)
    return float(np.abs(a.equilibrium.positions(s) - b.equilibrium.positions(s) @ turn.T).max())


def test_a_quarter_roll_of_four_tendons_is_the_next_channel_pulled():
    catheter = presets.back2016()
    angles = [t.angle for t in catheter.tendons]
    # channel k at angle a_k goes to a_k + pi/2 under the roll: which channel sits there
    moved = [
        int(np.argmin([abs(np.angle(np.exp(1j * (b - a - QUARTER)))) for b in angles]))
        for a in angles
    ]
    assert sorted(moved) == [0, 1, 2, 3]  # the preset's channels are at quarter turns

    def run(roll, tendon_of):
        # a tilted wall with friction, off the bending planes: the force and the slip have
        # components out of the plane of either tendon pair
        wall = Plane(point=[0.0, 0.012, 0.05], normal=[0.4, -1.0, -0.3], friction_coefficient=0.3)
        sim = ContactSimulator(catheter, Environment([wall]), 20)
        states = []
        for pulls in [
            (0.1, 0, 0.05, 0),
            (0.3, 0, 0.1, 0),
            (0.6, 0, 0.2, 0),
            (0.9, 0, 0.1, 0),
            (0.4, 0, 0, 0.2),
            (0.1, 0, 0, 0.1),
        ]:
            tensions = np.zeros(4)
            for k, pull in enumerate(pulls):
                tensions[tendon_of[k]] = pull
            states.append(sim.solve(tensions, roll=roll))
        return states

    rolled = run(QUARTER, [0, 1, 2, 3])
    moved_on = run(0.0, moved)
    touching = 0
    for a, b in zip(rolled, moved_on, strict=True):
        assert a.converged and b.converged
        assert _shape_distance(a, b) < 1e-9
        assert len(a.contacts) == len(b.contacts)
        for ca, cb in zip(a.contacts, b.contacts, strict=True):
            assert ca.arc_length == pytest.approx(cb.arc_length, abs=1e-12)
            assert np.allclose(ca.force, cb.force, atol=1e-9)
            assert ca.sliding == cb.sliding
        touching += bool(a.contacts)
    assert touching >= 3  # the wall is pressed, not just passed by


def test_rolling_the_catheter_is_rolling_the_environment_back():
    catheter = presets.yaftian()
    roll = 0.7
    turn = rotation_z(roll)

    def run(catheter_roll, environment_turn):
        wall = Plane(
            point=environment_turn @ [0.0032, 0.0, 0.036],
            normal=environment_turn @ [-1.0, 0.0, -0.2],
            friction_coefficient=0.3,
        )
        bump = Sphere(center=environment_turn @ [-0.0030, 0.0005, 0.03], radius=0.001)
        sim = ContactSimulator(
            catheter, Environment([wall, bump]), 20, insertion_range=(-0.005, 0.005)
        )
        steps = [(0.5, 0.2, 0.0), (1.5, 0.2, 0.0), (3.0, 0.2, 0.002), (4.0, 0.2, 0.004),
                 (2.0, 0.2, 0.004), (1.0, 0.2, 0.0), (3.0, 0.2, -0.003), (0.0, 2.5, -0.003),
                 (0.0, 4.0, -0.003), (0.5, 1.0, -0.003)]  # fmt: skip
        return [
            sim.solve([t1, t2], insertion=insertion, roll=catheter_roll)
            for t1, t2, insertion in steps
        ]

    rolled = run(roll, np.eye(3))
    turned_back = run(0.0, turn.T)
    sticking = sliding = 0
    for a, b in zip(rolled, turned_back, strict=True):
        assert a.converged and b.converged
        assert _shape_distance(a, b, turn) < 1e-9
        assert np.allclose(a.equilibrium.tip_rotation, turn @ b.equilibrium.tip_rotation)
        assert len(a.contacts) == len(b.contacts)
        for ca, cb in zip(a.contacts, b.contacts, strict=True):
            assert ca.arc_length == pytest.approx(cb.arc_length, abs=1e-12)
            assert ca.obstacle == cb.obstacle and ca.sliding == cb.sliding
            assert np.allclose(ca.force, turn @ cb.force, atol=1e-9)
            assert np.allclose(ca.normal, turn @ cb.normal, atol=1e-9)
            sticking += not ca.sliding
            sliding += ca.sliding
    assert sticking >= 1 and sliding >= 3  # both friction states are exercised
