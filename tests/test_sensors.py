"""Simulated sensors on simulation states.

Exact without noise, the stated noise with it, sensors fixed in the material move with the
insertion, and bad inputs say what is wrong.
"""

from __future__ import annotations

import numpy as np
import pytest

from models import ContactSimulator, Environment, ParameterError, presets, scenarios, sensors
from observer import ShapeMeasurement

CATHETER = presets.yaftian()
L = CATHETER.length
INSERTION_RANGE = (-0.01, 0.01)  # [m]


@pytest.fixture(scope="module")
def pressed_state():
    """A state of the wall-press scenario with the tip on the wall."""
    scenario = scenarios.press_wall(steps=4)
    *_, (_, state) = scenario.run()
    assert state.contacts
    return state


@pytest.fixture(scope="module")
def inserted():
    """A free catheter bent by a tendon at two insertions (one simulator, warm-started)."""
    sim = ContactSimulator(CATHETER, Environment([]), n_links=30, insertion_range=INSERTION_RANGE)
    return [sim.solve([0.8, 0.0], insertion=d) for d in (-0.005, 0.008)]


def test_read_functions_take_a_simulated_shape(pressed_state):
    shape = pressed_state.equilibrium
    rng = np.random.default_rng(1)
    s = np.linspace(0.0, L, 9)
    assert np.array_equal(sensors.read_positions(shape, s, 0.0, rng), shape.positions(s))
    assert np.array_equal(sensors.read_curvatures(shape, s, 0.0, rng), shape.curvatures(s)[:, :2])
    position, rotation = sensors.read_tip_pose(shape, 0.0, 0.0, rng)
    assert np.array_equal(position, shape.tip_position)
    assert np.allclose(rotation, shape.tip_rotation, atol=1e-15)


def test_read_state_without_noise_is_the_truth(pressed_state):
    s = np.linspace(0.005, L, 8)
    s_fbg = np.linspace(0.0025, L - 0.0025, 8)
    readings = sensors.read_state(
        pressed_state,
        s,
        s_fbg,
        rng=np.random.default_rng(2),
        position_std=0.0,
        curvature_std=0.0,
        tip_position_std=0.0,
        tip_rotation_std=0.0,
        tension_relative_std=0.0,
    )
    shape = pressed_state.equilibrium
    assert np.array_equal(readings.positions, shape.positions(s))
    assert np.array_equal(readings.curvatures, shape.curvatures(s_fbg)[:, :2])
    assert np.array_equal(readings.tip_position, shape.tip_position)
    assert np.array_equal(readings.tensions, pressed_state.tensions)
    assert readings.free_length == pytest.approx(L)
    assert "tip_position" not in readings.shape_measurement(tip=False)


def test_readings_feed_the_observers_shape_measurement(pressed_state):
    s = np.linspace(0.005, L, 8)
    readings = sensors.read_state(pressed_state, s, s - 0.0025, rng=np.random.default_rng(6))
    measurement = ShapeMeasurement(**readings.shape_measurement())
    assert np.array_equal(measurement.positions, readings.positions)
    assert np.array_equal(measurement.curvatures, readings.curvatures)
    assert np.array_equal(measurement.tip_rotation, readings.tip_rotation)


def test_read_state_noise_has_the_stated_size(pressed_state):
    # 4000 points: the sample standard deviation is within 3 % of the true one (its relative
    # standard error is 1/sqrt(2 * 12000) = 0.6 %, so 3 % is five of those).
    s = np.linspace(0.0, L, 4000)
    readings = sensors.read_state(
        pressed_state, s, s, rng=np.random.default_rng(3), position_std=2e-4, curvature_std=0.1
    )
    shape = pressed_state.equilibrium
    assert np.std(readings.positions - shape.positions(s)) == pytest.approx(2e-4, rel=0.03)
    assert np.std(readings.curvatures - shape.curvatures(s)[:, :2]) == pytest.approx(0.1, rel=0.03)
    again = sensors.read_state(
        pressed_state, s, s, rng=np.random.default_rng(3), position_std=2e-4, curvature_std=0.1
    )
    assert np.array_equal(again.positions, readings.positions)  # seeded: reproducible


def test_material_arc_lengths_move_with_the_insertion():
    s0 = np.array([0.0, 0.01, 0.03])
    assert np.allclose(sensors.material_arc_lengths(s0, 0.004), s0 + 0.004)
    assert np.allclose(sensors.material_arc_lengths(s0[1:], -0.01), [0.0, 0.02])
    assert sensors.material_arc_lengths(0.02, 0.0) == pytest.approx([0.02])
    with pytest.raises(ParameterError, match="inside the introducer"):
        sensors.material_arc_lengths(s0, -0.005)
    with pytest.raises(ParameterError, match=">= 0"):
        sensors.material_arc_lengths([-0.001, 0.01], 0.0)
    with pytest.raises(ParameterError, match="insertion"):
        sensors.material_arc_lengths(s0, float("nan"))
    with pytest.raises(ParameterError, match="1-D"):
        sensors.material_arc_lengths(np.zeros((2, 2)), 0.0)


def test_material_sensors_read_the_same_material_point(inserted):
    # The chain of the simulator is the catheter at its longest free length: a material point
    # keeps its chain arc length (s0 + largest insertion) whatever the insertion, and its
    # position there is the exit-frame position shifted by the exit's chain arc length.
    s0 = np.array([0.008, 0.02, 0.03])
    high = INSERTION_RANGE[1]
    for state in inserted:
        readings = sensors.read_state(
            state,
            s0,
            s0,
            rng=np.random.default_rng(4),
            position_std=0.0,
            curvature_std=0.0,
            material=True,
        )
        assert np.allclose(readings.arc_lengths, s0 + state.insertion)
        shape = state.equilibrium
        material = shape.configuration.positions(s0 + high) - [0.0, 0.0, shape.exit_arc_length]
        assert np.allclose(readings.positions, material, atol=1e-15)
    # Without `material` the same numbers are places from the exit: other material points
    # (8 mm of insertion apart, so their positions differ by millimetres).
    state = inserted[1]
    fixed = sensors.read_state(
        state, s0, s0, rng=np.random.default_rng(4), position_std=0.0, curvature_std=0.0
    )
    assert np.allclose(fixed.positions, state.equilibrium.positions(s0), atol=1e-15)
    assert np.min(np.linalg.norm(fixed.positions - readings.positions, axis=1)) > 1e-3


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"arc_lengths": [0.0, 0.05]}, "free length"),
        ({"arc_lengths": [0.02, 0.01]}, "increasing"),
        ({"arc_lengths": []}, "non-empty"),
        ({"curvature_arc_lengths": [float("nan")]}, "curvature_arc_lengths"),
        ({"position_std": -1.0}, "position_std"),
        ({"rng": 0}, "rng"),
        ({"material": 1}, "material"),
    ],
)
def test_read_state_bad_inputs_say_what_is_wrong(pressed_state, kwargs, match):
    arguments = {
        "arc_lengths": [0.01, 0.02],
        "curvature_arc_lengths": [0.01, 0.02],
        "rng": np.random.default_rng(5),
    }
    arguments.update(kwargs)
    with pytest.raises(ParameterError, match=match):
        sensors.read_state(pressed_state, **arguments)


def test_read_state_refuses_what_is_not_a_state(pressed_state):
    with pytest.raises(ParameterError, match="SimulationState"):
        sensors.read_state(pressed_state.equilibrium, [0.01], [0.01], rng=np.random.default_rng())
