"""The effective tension gains: the controller linearizes about the measured shape.

The plant differs from the controller's model as in every closed-loop run (4x the links,
stiffness +20 %, tendon channel friction 0.1 the model does not know): at the same tensions
its tip is millimetres from the model's. With the gains fitted to the measured shape, the
model's tip at the measured inputs and its tip response to the tendons are the plant's.
"""

from __future__ import annotations

import numpy as np
import pytest

from models import ContactSimulator, Environment, presets
from observer import InputError, SteeringMPC, TipTarget
from observer.control import TensionCalibration
from observer.control.loop import (
    PlantDifferences,
    controller_catheter,
    plant_catheter,
    read_sensors,
)

N_LINKS = 30
#: A tension that bends Back et al.'s catheter by about 90 degrees [N].
BEND = np.array([1.5, 0.0, 0.3, 0.0])


@pytest.fixture(scope="module")
def plant():
    differences = PlantDifferences()
    catheter = plant_catheter(presets.back2016(), differences)
    return ContactSimulator(catheter, Environment([]), N_LINKS * differences.links_factor)


def _controller(calibrated: bool) -> SteeringMPC:
    return SteeringMPC(
        controller_catheter(presets.back2016()),
        n_links=N_LINKS,
        tension_rate=20.0,
        tension_calibration=TensionCalibration() if calibrated else None,
    )


def _model_tip_at_measured_inputs(mpc: SteeringMPC, tensions: np.ndarray) -> np.ndarray:
    lin = mpc.last_linearization
    assert lin is not None
    return lin.tip + lin.contact_tip_jacobian() @ (tensions - lin.inputs)


def _hold(mpc, plant, steps, rng):  # noqa: ANN001, ANN202
    """Steps of the controller on a plant held at BEND; returns the last measurement."""
    state = plant.solve(BEND)
    for _ in range(steps):
        shape, readings = read_sensors(state, 16, PlantDifferences(), rng)
        mpc.step(readings.tensions, shape, target=TipTarget(position=shape.tip_position))
    return state, shape, readings


@pytest.mark.parametrize("calibrated", [False, True])
def test_model_tip_at_the_measured_inputs_is_the_measured_tip(plant, calibrated):
    """With the gains the model's tip is within 1.5 mm of the plant's; without, 14 mm off.

    1.5 mm: one gain per tendon fits the whole measured shape (17 points) in least squares,
    and leaves what the friction's distribution along the tendon bends differently (the
    plant's attenuation grows along the bend; measured 0.6-1.0 mm over steps 30-60, seed 0);
    the output disturbance removes that. Without the gains the model is 13-15 mm off.
    """
    rng = np.random.default_rng(0)
    mpc = _controller(calibrated)
    state, shape, readings = _hold(mpc, plant, 40, rng)
    model = _model_tip_at_measured_inputs(mpc, readings.tensions)
    miss = float(np.linalg.norm(model - state.equilibrium.tip_position))
    if calibrated:
        assert miss < 1.5e-3, miss
        gains = mpc.tension_gains.value
        # The stiffness alone is a gain of 1/1.2; the friction lowers it further; the
        # slack tendons take the catheter's common gain.
        assert 0.5 < gains[0] < 1 / 1.2, gains
        assert gains[1] == gains[3] == mpc.tension_gains.common, gains
    else:
        assert miss > 10e-3, miss


def test_tip_response_to_the_tendon_is_the_plants(plant):
    """The command-space tip response to the bending tendon against the plant's.

    The plant's by a central difference of +-0.05 N (its friction smooth, no contact); the
    gains must bring the model's response within 15 % of it where the nominal model is
    more than 25 % off (a stiffer plant whose tendons lose tension in their channels).
    """
    rng = np.random.default_rng(1)
    h = 0.05  # [N]
    e = np.array([1.0, 0.0, 0.0, 0.0])
    plus = plant.solve(BEND + h * e).equilibrium.tip_position
    minus = plant.solve(BEND - h * e).equilibrium.tip_position
    truth = (plus - minus) / (2 * h)
    errors = {}
    for calibrated in (False, True):
        mpc = _controller(calibrated)
        _hold(mpc, plant, 40, rng)
        lin = mpc.last_linearization
        errors[calibrated] = np.linalg.norm(lin.tip_jacobian[:, 0] - truth) / np.linalg.norm(truth)
    assert errors[True] < 0.15, errors
    assert errors[False] > 0.25, errors


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"filter_gain": 0.0}, "filter_gain"),
        ({"step_std": -1.0}, "step_std"),
        ({"bounds": (1.2, 2.0)}, "lower < 1 < upper"),
        ({"bounds": 3.0}, "bounds"),
        ({"min_tension": -0.1}, "min_tension"),
    ],
)
def test_bad_calibration_settings_are_refused(options, match):
    with pytest.raises(InputError, match=match):
        TensionCalibration(**options)


def test_calibration_is_refused_with_the_nlp_prediction_and_wrong_types():
    catheter = controller_catheter(presets.back2016())
    with pytest.raises(InputError, match="TensionCalibration"):
        SteeringMPC(catheter, n_links=10, tension_calibration=0.9)
    with pytest.raises(InputError, match="NLP"):
        SteeringMPC(
            catheter, n_links=10, prediction="nlp", tension_calibration=TensionCalibration()
        )


def test_a_gain_at_its_bound_is_reported_on_the_command(plant):
    """The plant answers a tendon at about 0.8 of the model: gains bounded above 0.95 stop."""
    rng = np.random.default_rng(4)
    state = plant.solve(BEND)
    reported = {}
    for bounds in ((0.3, 2.0), (0.95, 2.0)):
        mpc = SteeringMPC(
            controller_catheter(presets.back2016()),
            n_links=N_LINKS,
            tension_rate=20.0,
            tension_calibration=TensionCalibration(bounds=bounds),
        )
        for _ in range(8):
            shape, readings = read_sensors(state, 16, PlantDifferences(), rng)
            command = mpc.step(readings.tensions, shape, target=TipTarget(shape.tip_position))
        reported[bounds] = command.gains_at_bound
    assert reported[0.3, 2.0] == ()
    pulled = tuple(int(i) for i in np.flatnonzero(BEND > 0))
    assert set(pulled) <= set(reported[0.95, 2.0]), reported
    assert (
        _controller(False)
        .step(np.zeros(4), shape, target=TipTarget(shape.tip_position))
        .gains_at_bound
        == ()
    )


def test_reset_forgets_the_gains(plant):
    mpc = _controller(True)
    _hold(mpc, plant, 5, np.random.default_rng(2))
    assert not np.allclose(mpc.tension_gains.value, 1.0)
    mpc.reset()
    assert np.allclose(mpc.tension_gains.value, 1.0)


def test_sampled_shape_response_matches_finite_differences():
    """The sampled points' tension response against central differences of the statics.

    Seeded random tensions, a load on the body (held fixed: the fit's loads), points along
    the whole length; step 1e-4 N (the response is smooth: the truncation error is ~1e-8 of
    the response), tolerance 1e-5 relative (the equilibria are converged to ~1e-12 by
    repeated Newton steps).
    """
    from observer.control.actuators import ActuatorLayout
    from observer.control.prediction import PRBPrediction, ShapeSampling

    catheter = controller_catheter(presets.back2016())
    layout = ActuatorLayout.build(4, (0.0, 5.0), 20.0, None, 0.01, None, None)
    rng = np.random.default_rng(3)
    sampling = ShapeSampling(np.linspace(0.0, catheter.length, 9), roll=0.3)
    body_arc, body_force = np.array([0.03]), np.array([[0.02, -0.01, 0.0]])

    def converged(tensions):  # noqa: ANN001, ANN202
        model = PRBPrediction(catheter, 20, layout)
        for _ in range(6):
            lin = model.linearize(
                tensions, body_arc_lengths=body_arc, body_forces=body_force, sampling=sampling
            )
        return lin

    for _ in range(2):
        tensions = rng.uniform(0.0, 1.5, 4)
        samples = converged(tensions).samples
        h = 1e-4
        for j in range(4):
            e = h * np.eye(4)[j]
            plus = converged(tensions + e).samples.positions
            minus = converged(tensions - e).samples.positions
            numeric = (plus - minus) / (2 * h)
            scale = np.abs(numeric).max()
            np.testing.assert_allclose(
                samples.tension_response[:, :, j], numeric, atol=1e-5 * scale, rtol=0
            )
