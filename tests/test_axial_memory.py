"""The temporal memory of friction states: when a remembered state is dropped."""

from __future__ import annotations

import math

import numpy as np
import pytest

from observer.axial_memory import AxialMemory, RememberedContact

THRESHOLD = 6.63  # chi-square, 1 degree of freedom, 99 %
MU = 0.5


def _memory(direction, angle_sd=0.02):
    memory = AxialMemory(MU, merge_distance=0.004, correlation_frames=10.0)
    memory.entries = [RememberedContact(0.05, -0.2, 0.1, (np.asarray(direction), angle_sd))]
    return memory


def _turned(angle):
    return np.array([math.cos(angle), math.sin(angle), 0.0])


@pytest.mark.parametrize("degrees", [0.0, 20.0, 50.0])
def test_a_turn_within_the_cone_keeps_the_state(degrees):
    # On a wall that stays put, friction can turn the force by up to 2 atan(0.5) = 53 deg.
    memory = _memory(_turned(0.0))
    unseen = [(-0.3, 1.0)]  # the data barely see the ratio: its own test cannot fire
    assert not memory.stale([0.05], unseen, THRESHOLD, [(_turned(math.radians(degrees)), 0.02)])


def test_a_turn_beyond_the_cone_is_a_new_friction_state():
    memory = _memory(_turned(0.0))
    unseen = [(-0.3, 1.0)]
    assert memory.stale([0.05], unseen, THRESHOLD, [(_turned(math.radians(85.0)), 0.02)]) == {0}
    # ... unless the direction is too uncertain to tell (a weak lateral force)
    assert not memory.stale([0.05], unseen, THRESHOLD, [(_turned(math.radians(85.0)), 0.4)])
    # ... and without directions only the ratio's test applies
    assert not memory.stale([0.05], unseen, THRESHOLD)


def test_the_ratio_test_still_fires_without_a_turn():
    memory = _memory(_turned(0.0))
    seen = [(0.4, 1e-4)]  # the data put the ratio far from the remembered -0.2
    assert memory.stale([0.05], seen, THRESHOLD, [(_turned(0.0), 0.02)]) == {0}


def test_remember_keeps_the_direction_for_the_next_frame():
    memory = AxialMemory(MU, merge_distance=0.004, correlation_frames=10.0)
    direction = (_turned(0.3), 0.05)
    memory.remember([0.05, 0.02], [(-0.1, 0.01), None], [direction, None])
    (entry,) = memory.entries  # the contact without a ratio is not remembered
    assert entry.direction is direction
    memory.remember([0.05], [(-0.1, 0.01)])
    assert memory.entries[0].direction is None
