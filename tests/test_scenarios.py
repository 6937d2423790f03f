"""Scenarios of models.scenarios run through the contact simulator and behave physically.

Each scenario runs its own steps (or a stated subset) through a ContactSimulator; every state
must converge with complementarity and cone residuals below the simulator's own 1e-9, and the
physics must be sensible: the pressed tip's force grows with the tension, the force follows the
moving wall, the tip advances along the vessel and stays inside it, the tip stays inside the
atrium. The scenarios are computed once per module (a few seconds on one core).
"""

from __future__ import annotations

import numpy as np
import pytest

from models import ContactSimulator, ParameterError, scenarios

#: Residual bound of a converged state [m] and [N]: the simulator's own convergence test.
RESIDUAL = 1e-9
#: How far the tube may dip into a rigid wall between the simulator's sample points [m]:
#: a link is straight between its joints, the wall's curvature is at most 1/(12 mm), so the
#: sagitta of a 1.1 mm link over it is below 1e-5 m; 1e-6 on plane walls.
SAGITTA_CURVED = 2e-5


def run(scenario, times=None):
    simulator = scenario.simulator()
    states = [state for _, state in scenario.run(simulator, times)]
    for state in states:
        assert state.converged, state.message
        assert state.complementarity < RESIDUAL and state.cone < RESIDUAL
    return states


@pytest.fixture(scope="module")
def pressed():
    scenario = scenarios.press_wall(steps=16)
    return scenario, run(scenario)


@pytest.fixture(scope="module")
def beating():
    scenario = scenarios.moving_wall(steps_per_period=20)
    return scenario, run(scenario)


def test_press_wall_force_grows_with_tension_after_touching(pressed):
    scenario, states = pressed
    wall = scenario.environment.obstacles[0]
    radius = 0.5 * scenario.catheter.outer_diameter
    normal_forces = np.array([sum(c.force @ c.normal for c in s.contacts) for s in states])
    tensions = np.array([s.tensions[0] for s in states])
    touching = normal_forces > 0.0
    first = int(np.argmax(touching))
    # Free before the touch, in contact from then on (the tension only grows).
    assert 0 < first < len(states) - 3 and touching[first:].all() and not touching[:first].any()
    assert np.all(np.diff(normal_forces[first:]) > 0.0), normal_forces
    for state in states[first:]:
        (contact,) = state.contacts
        assert contact.arc_length == pytest.approx(scenario.catheter.length)  # at the tip
        tangential = np.linalg.norm(
            contact.force - (contact.force @ contact.normal) * contact.normal
        )
        assert tangential <= wall.friction_coefficient * (contact.force @ contact.normal) * (
            1 + 1e-6
        )
    # The free tip crosses the wall's position between the last free step and the first touch.
    free = states[first - 1].equilibrium.tip_position
    assert wall.query(free[None]).distance[0] > radius
    points = states[-1].equilibrium.positions(np.linspace(0.0, scenario.catheter.length, 81))
    assert np.all(wall.query(points).distance > radius - 1e-6)
    assert tensions[-1] == pytest.approx(1.5)


def test_moving_wall_force_follows_the_wall(beating):
    scenario, states = beating
    motion = scenario.motions[0]
    wall = scenario.environment.obstacles[0]
    times = scenario.times
    advance = np.array([motion.displacement(t) @ motion.direction for t in times])
    force = np.array([s.total_contact_force @ motion.direction for s in states])
    assert np.all(force > 0.0), "the tip stays on the wall (preloaded) over the period"
    half = len(times) // 2
    assert times[half] == pytest.approx(0.5 / motion.frequency)
    # Advancing (first half), the wall pushes harder; retreating, less.
    assert np.all(np.diff(advance[: half + 1]) > 0) and np.all(np.diff(force[: half + 1]) > 0)
    assert np.all(np.diff(advance[half:]) < 0) and np.all(np.diff(force[half:]) < 0)
    assert advance[half] == pytest.approx(2 * motion.amplitude)
    # The wall ends where it started; its position helper is where move_obstacles put it.
    scenario.move_obstacles(0.25)
    assert np.allclose(wall.point, motion.position(0.25), atol=1e-15)
    assert np.allclose(motion.position(0.25) - motion.origin, motion.amplitude * motion.direction)
    scenario.reset()
    assert np.allclose(wall.point, motion.origin)


def test_vessel_insertion_tip_advances_inside_the_vessel():
    scenario = scenarios.vessel_insertion(steps=12)
    vessel = scenario.environment.obstacles[0]
    radius = 0.5 * scenario.catheter.outer_diameter
    scenario.environment.check_clear(scenario.straight_positions(), radius)  # starts inside
    assert 10e-3 <= scenario.insertion_range[1] - scenario.insertion_range[0]
    states = run(scenario)
    s_line = np.linspace(0.0, vessel.length, 4001)
    line = vessel.point_at(s_line)
    along, body_contacts = [], 0
    for state in states:
        free = scenario.catheter.length + state.insertion
        points = state.equilibrium.positions(np.linspace(0.0, free, 121))
        assert np.all(vessel.query(points).distance > radius - SAGITTA_CURVED)
        tip = state.equilibrium.tip_position
        along.append(s_line[np.argmin(np.linalg.norm(line - tip, axis=1))])
        body_contacts += sum(c.arc_length < free - 2e-3 for c in state.contacts)
    assert np.all(np.diff(along) > 0.0), along
    # The tip went through the bend: past the straight part and half the arc.
    assert along[-1] > 20e-3 + 0.5 * np.pi * 12e-3
    assert body_contacts > 0, "the body leans on the wall, not only the tip"


def test_atrium_tip_stays_inside_the_sphere():
    scenario = scenarios.atrium()
    sphere = scenario.environment.obstacles[0]
    radius = 0.5 * scenario.catheter.outer_diameter
    states = run(scenario)
    inside = [
        sphere.radius - np.linalg.norm(s.equilibrium.tip_position - sphere.center) for s in states
    ]
    assert np.all(np.array(inside) > radius - 1e-6)
    touching = [bool(s.contacts) for s in states]
    assert touching[-1] and not touching[0], "the bent tip reaches the wall"
    # On the wall, the inserted catheter slides its tip along it: the tip's polar angle about
    # the centre (from +z toward +x, the bending side) grows at every step.
    first = touching.index(True)
    polar = []
    for state in states[first:]:
        offset = state.equilibrium.tip_position - sphere.center
        polar.append(np.arctan2(offset[0], offset[2]))
    assert np.all(np.diff(polar) > 0.0), np.degrees(polar)
    assert polar[-1] - polar[0] > np.radians(45.0)


def test_schedule_interpolates_and_holds_its_ends():
    schedule = scenarios.Schedule(
        np.array([0.0, 1.0, 3.0]), np.array([[0.0, 2.0], [1.0, 2.0], [3.0, 0.0]])
    )
    assert np.allclose(schedule(0.5), [0.5, 2.0])
    assert np.allclose(schedule(2.0), [2.0, 1.0])
    assert np.allclose(schedule(-1.0), [0.0, 2.0]) and np.allclose(schedule(9.0), [3.0, 0.0])
    scalar = scenarios.Schedule(np.array([0.0, 2.0]), np.array([0.0, -4.0]))
    assert float(scalar(0.5)) == pytest.approx(-1.0)
    assert float(scenarios.Schedule.constant(0.3)(7.0)) == pytest.approx(0.3)
    with pytest.raises(ParameterError, match="times"):
        scenarios.Schedule(np.array([0.0, 0.0]), np.zeros(2))
    with pytest.raises(ParameterError, match="values"):
        scenarios.Schedule(np.array([0.0, 1.0]), np.zeros(3))


def test_scenario_inputs_follow_their_schedules():
    scenario = scenarios.vessel_insertion()
    low, high = scenario.insertion_range
    first, last = scenario.inputs(scenario.times[0]), scenario.inputs(scenario.times[-1])
    assert first.insertion == pytest.approx(low) and last.insertion == pytest.approx(high)
    assert first.tensions[0] == 0.0 and last.tensions[0] > 0.0  # steering in the bend only
    ramp = scenarios.press_wall(max_tension=1.2, duration=2.0)
    assert ramp.inputs(1.0).tensions == pytest.approx([0.6, 0.0])


@pytest.mark.parametrize(
    ("build", "kwargs", "match"),
    [
        (scenarios.press_wall, {"steps": 1}, "steps"),
        (scenarios.press_wall, {"tilt": np.pi / 2}, "tilt"),
        (scenarios.press_wall, {"gap": -1e-3}, "gap"),
        (scenarios.press_wall, {"tendon": 2}, "tendon"),
        (scenarios.moving_wall, {"preload": 3e-3}, "starts inside"),
        (scenarios.moving_wall, {"frequency": 0.0}, "frequency"),
        (scenarios.vessel_insertion, {"start_free_length": 30e-3}, "start_free_length"),
        (scenarios.vessel_insertion, {"clearance": 0.0}, "clearance"),
        (scenarios.vessel_insertion, {"final_insertion": -0.05}, "final_insertion"),
        (scenarios.atrium, {"entry_depth": 0.03}, "entry_depth"),
        (scenarios.atrium, {"entry_depth": 1e-3}, "starts inside"),
        (scenarios.atrium, {"catheter": "yaftian"}, "catheter"),
    ],
)
def test_bad_scenario_arguments_say_what_is_wrong(build, kwargs, match):
    with pytest.raises(ParameterError, match=match):
        build(**kwargs)


def test_run_refuses_a_simulator_of_another_environment():
    scenario = scenarios.press_wall(steps=2)
    other = scenarios.press_wall(steps=2)
    simulator = ContactSimulator(other.catheter, other.environment, n_links=10)
    with pytest.raises(ParameterError, match="environment"):
        next(scenario.run(simulator))
