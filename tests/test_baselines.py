"""The source papers' methods (observer.baselines): accuracy on their own setting, bad inputs.

Data come from the independent Cosserat rod of tests/references.py (not the baselines' models),
read through the simulated sensors of tests/scenarios.py.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from models import ContactSimulator, presets
from observer import InputError
from observer.baselines import (
    BackEstimator,
    BackModel,
    DynamicGMM,
    KhanEstimator,
    LearnedTipForce,
    MethodLimitError,
    MotorCurrentModel,
    YaftianEstimator,
    YuController,
    palpation_data,
    palpation_features,
    yu_training_data,
)
from observer.baselines.yaftian_learned import KINDS
from tests import scenarios
from tests.references import cosserat_rod

KHAN_CONTACTS = (
    (0.15, np.array([0.0, -0.08, 0.0])),
    (0.26, np.array([0.05, 0.04, 0.0])),
    (0.34, np.array([-0.03, 0.0, -0.005])),
)


def _lateral_errors(frame, forces) -> np.ndarray:  # noqa: ANN001
    return np.array(
        [
            np.linalg.norm(scenarios.lateral(f_hat - f, t))
            for (_, f), t, f_hat in zip(frame.contacts, frame.tangents, forces, strict=True)
        ]
    )


# ------------------------------------------------------------------------------------ Khan
@pytest.mark.parametrize("noise", [False, True])
def test_khan_known_contacts_on_the_340mm_catheter(rng, noise) -> None:
    """Three known contacts, FBG shape: within the paper's 0.03 N RMSE.

    Noise-free and undamped (Eq. 4 with damping 1e-6), what is left is the PRB chain's
    discretization (10.6 mm links) and reading the joint angles off interpolated curvature:
    below 10 mN across the tangent. With the FBG noise (0.05 1/m per grating) and the default
    damping, the whole vector error stays within the paper's 30 mN.
    """
    catheter = presets.khan()
    estimator = KhanEstimator(catheter, damping=0.03 if noise else 1e-6)
    frame = scenarios.simulate(
        catheter, [], list(KHAN_CONTACTS), rng, positions=False, curvatures=True, noise=noise
    )
    shape = frame.shape
    estimate = estimator.estimate(
        shape.curvature_arc_lengths, shape.curvatures, [s for s, _ in KHAN_CONTACTS]
    )
    if noise:
        errors = [np.linalg.norm(e - f) for e, (_, f) in zip(estimate.forces, KHAN_CONTACTS)]
        assert np.sqrt(np.mean(np.square(errors))) < 0.03, errors
    else:
        assert np.max(_lateral_errors(frame, estimate.forces)) < 0.01


def test_khan_bad_inputs() -> None:
    catheter = presets.khan()
    estimator = KhanEstimator(catheter)
    s = np.linspace(0.01, 0.33, 32)
    u = np.zeros((32, 2))
    with pytest.raises(InputError, match="shape"):
        estimator.estimate(s, u[:, :1], [0.34])
    u_nan = u.copy()
    u_nan[3, 1] = np.nan
    with pytest.raises(InputError, match="finite"):
        estimator.estimate(s, u_nan, [0.34])
    with pytest.raises(InputError, match="increasing"):
        estimator.estimate(s[::-1], u, [0.34])
    with pytest.raises(InputError, match="increasing"):
        estimator.estimate(s, u, [0.5])
    with pytest.raises(MethodLimitError, match="known"):
        estimator.estimate(s, u, [])
    with pytest.raises(MethodLimitError, match="passive"):
        KhanEstimator(presets.yaftian())
    with pytest.raises(InputError, match="damping"):
        KhanEstimator(catheter, damping=-1.0)


# --------------------------------------------------------------------------------- Yaftian
def _planar_rod_frame(tension: float, magnitude: float, noise_std: float, rng) -> tuple:  # noqa: ANN001
    """A Yaftian tip-contact frame from the rod: 100 centreline points (an image's density)."""
    catheter = presets.yaftian()
    force = magnitude * np.array([-1.0, 0.0, -0.14]) / np.hypot(1.0, 0.14)
    s = np.linspace(catheter.length / 100, catheter.length, 100)
    section = catheter.sections[0]
    rod = cosserat_rod(
        catheter.length,
        [(catheter.length, section.bending_stiffness, section.torsional_stiffness)],
        tendons=[(t.offset, t.angle, t.anchor, T) for t, T in zip(catheter.tendons, [tension, 0])],
        loads=[(catheter.length, force, np.zeros(3))],
        eval_arc_lengths=s,
    )
    positions = rod["positions"] + rng.normal(scale=noise_std, size=(100, 3)) * [1, 0, 1]
    return positions, force, rod["rotations"][-1][:, 2]


@pytest.mark.parametrize(("noise_std", "bound"), [(0.0, 2e-3), (2e-5, 0.03)])
def test_yaftian_pseudo_inverse_tip_force(rng, noise_std, bound) -> None:
    """Lateral tip force from a planar centreline: exact-ish without noise, tens of mN with it.

    Noise-free the cubic fit of the rod's centreline leaves a few mN (the rod's curvature is
    not a quadratic); with 20 um of image noise the curvature of the fit carries most of the
    error (the thesis reports 5-12 mN RMS); the axial part is hardly observable on this
    nearly straight tip, so only the lateral part is bounded.
    """
    estimator = YaftianEstimator(presets.yaftian())
    errors = []
    for tension, magnitude in [(0.4, 0.05), (0.9, 0.1), (1.4, 0.2)]:
        positions, force, tangent = _planar_rod_frame(tension, magnitude, noise_std, rng)
        estimate = estimator.estimate(positions, [tension, 0.0])
        errors.append(np.linalg.norm(scenarios.lateral(estimate.force - force, tangent)))
        assert estimate.force[1] == 0.0
    assert np.sqrt(np.mean(np.square(errors))) < bound, errors


def test_yaftian_bad_inputs() -> None:
    estimator = YaftianEstimator(presets.yaftian())
    s = np.linspace(0.001, 0.04, 32)
    planar = np.column_stack([0.1 * s**2, np.zeros(32), s])
    with pytest.raises(MethodLimitError, match="planar"):
        estimator.estimate(planar + np.column_stack([0 * s, 0.05 * s, 0 * s]), [0.5, 0.0])
    with pytest.raises(InputError, match="shape"):
        estimator.estimate(planar[:, :2], [0.5, 0.0])
    with pytest.raises(InputError, match="shape"):
        estimator.estimate(planar, [0.5])
    with pytest.raises(InputError, match=">= 0"):
        estimator.estimate(planar, [-0.5, 0.0])
    bad = planar.copy()
    bad[4, 2] = np.nan
    with pytest.raises(InputError, match="finite"):
        estimator.estimate(bad, [0.5, 0.0])
    with pytest.raises(InputError, match="at least"):
        estimator.estimate(planar[:3], [0.5, 0.0])
    with pytest.raises(MethodLimitError, match="two antipodal tendons"):
        YaftianEstimator(presets.back2016())
    with pytest.raises(MethodLimitError, match="sections"):
        YaftianEstimator(scenarios.long_catheter())


def test_motor_current_model() -> None:
    """Eq. 27 with the thesis's constants: 0.9 A holds 1.52 N; and back."""
    motor = MotorCurrentModel()
    assert motor.tension([0.9])[0] == pytest.approx(1.521, abs=1e-3)
    assert motor.current(motor.tension([0.3, 0.7])) == pytest.approx([0.3, 0.7])
    with pytest.raises(InputError, match=">= 0"):
        motor.tension([-0.1])
    with pytest.raises(InputError, match="motor_constant"):
        MotorCurrentModel(motor_constant=0.0)


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_yaftian_learned_models_on_held_out_trials(kind) -> None:
    """Each learned model, trained on 12 simulated trials, on 3 held-out ones (slow).

    The forest has 200 trees; ``test_yaftian_learned_svr_fast`` runs one model by default.

    The thesis reports an RMSE of 11.8-12.1 mN and 97-98 % contact accuracy on its test set;
    small models on little data are bounded a bit looser: 25 mN and 90 %.
    """
    pytest.importorskip("sklearn")
    data = palpation_data(presets.yaftian(), 15, np.random.default_rng(5))
    train, test = data.split(0.2)
    assert set(train.trials).isdisjoint(test.trials)
    _check_learned(kind, train, test)


def _check_learned(kind, train, test) -> None:  # noqa: ANN001
    model = LearnedTipForce(kind, seed=1).fit(train)
    rms = np.sqrt(np.mean((model.predict_force(test.features) - test.forces) ** 2))
    accuracy = np.mean(model.predict_contact(test.features) == test.in_contact)
    assert rms < 0.025, (kind, rms)
    assert accuracy > 0.9, (kind, accuracy)
    assert model.n_training_samples == len(train.forces) and model.model_bytes > 0


def test_yaftian_learned_svr_fast() -> None:
    """The SVR on 12 trials (9 to train, 3 held out), same bounds as the slow test.

    Over seeds 6-9 this gives 5.6-8.4 mN and 90.5-93.7 %: the bounds hold with margin.
    """
    pytest.importorskip("sklearn")
    train, test = palpation_data(presets.yaftian(), 12, np.random.default_rng(7)).split(0.25)
    _check_learned("svr", train, test)


def test_yaftian_learned_bad_inputs() -> None:
    pytest.importorskip("sklearn")
    with pytest.raises(InputError, match="kind"):
        LearnedTipForce("xgboost")
    model = LearnedTipForce("svr")
    with pytest.raises(InputError, match="fit"):
        model.predict_force(np.zeros((3, 4)))
    data = palpation_data(presets.yaftian(), 2, np.random.default_rng(0))
    model.fit(data)
    with pytest.raises(InputError, match="shape"):
        model.predict_force(np.zeros((3, 3)))
    with pytest.raises(InputError, match="finite"):
        model.predict_contact(np.full((2, 4), np.nan))
    with pytest.raises(InputError, match="rate"):
        palpation_features([0.1, 0.2], [0.0, 1e-5], 0.0)
    with pytest.raises(InputError, match="samples"):
        palpation_features([0.1], [0.0], 33.0)
    with pytest.raises(MethodLimitError, match="two tendons"):
        palpation_data(presets.back2016(), 1, np.random.default_rng(0))


# ------------------------------------------------------------------------------------ Back
def test_back_model_tension_only_is_an_arc() -> None:
    """Without friction, Eq. 3-10 bend the tip at constant curvature r T / EI.

    Eq. 9 steps each section along its end angle: the tip is off the arc by about half a
    section's turn times the length (first order in ds), here below 2 % of the length.
    Friction (Eq. 11-12) can only reduce the bend.
    """
    catheter = scenarios.frictionless(presets.back2016())
    model = BackModel(catheter)
    tension = 0.3  # [N]
    kappa = catheter.tendons[0].offset * tension / catheter.sections[0].bending_stiffness
    theta = kappa * catheter.length
    arc_tip = np.array([(1 - np.cos(theta)) / kappa, 0.0, np.sin(theta) / kappa])
    tip = model.shape([tension, 0.0, 0.0, 0.0]).tip_position
    assert np.linalg.norm(tip - arc_tip) < 0.02 * catheter.length, (tip, arc_tip)
    rubbing = BackModel(presets.back2016()).shape([tension, 0.0, 0.0, 0.0]).tip_position
    assert 0.0 < rubbing[0] < tip[0]


def test_back_tip_force_from_tip_position(rng) -> None:
    """Eq. 22-23 on the rod's 3D tip contacts (10-30 mN): within the paper's 11.7 mN, roughly.

    The direction of the force is taken from the tip's displacement, which is not the force's
    direction on a bent tip (the axial stiffness is far higher): that, not the noise, sets the
    error. Bound: 20 mN RMS of the vector error (the paper: 11.7 mN of the magnitude).
    """
    frames = scenarios.back_tip_frames(4, rng, positions=False, tip_pose=True)
    estimator = BackEstimator(scenarios.frictionless(presets.back2016()))
    errors = [
        np.linalg.norm(
            estimator.estimate(f.shape.tip_position, f.tensions).force - f.contacts[0][1]
        )
        for f in frames
    ]
    assert np.sqrt(np.mean(np.square(errors))) < 0.02, errors


def test_back_bad_inputs() -> None:
    estimator = BackEstimator(presets.back2016())
    with pytest.raises(InputError, match="shape"):
        estimator.estimate([0.0, 0.05], [0.1, 0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="shape"):
        estimator.estimate([0.0, 0.0, 0.05], [0.1, 0.0])
    with pytest.raises(InputError, match="finite"):
        estimator.estimate([0.0, np.nan, 0.05], [0.1, 0.0, 0.0, 0.0])
    with pytest.raises(InputError, match=">= 0"):
        estimator.estimate([0.0, 0.0, 0.05], [-0.1, 0.0, 0.0, 0.0])
    with pytest.raises(MethodLimitError, match="sections"):
        BackEstimator(scenarios.long_catheter())
    with pytest.raises(MethodLimitError, match="no tendons"):
        BackEstimator(presets.khan())
    with pytest.raises(InputError, match="probe_force"):
        BackEstimator(presets.back2016(), probe_force=0.0)
    with pytest.raises(InputError, match="load_arc_length"):
        BackModel(presets.back2016()).shape([0.1, 0, 0, 0], 0.5, [0.0, 0.01, 0.0])


# -------------------------------------------------------------------------------------- Yu
def test_dynamic_gmm_regression_and_online_update() -> None:
    """GMR (Eq. 9-12) of a smooth curve, forward and inverse; Alg. 1 keeps N_k Gaussians.

    Eight sweeps of 100 noise-free samples of y = x^3 + x on [0, 1] (as the paper's repeated
    pitch-stretch procedures: the first N_k observations cover the range) with 200 Gaussians
    of width 0.03: kernel regression errs by a fraction of the width times the slope.
    """
    x = np.tile(np.linspace(0.0, 1.0, 100), 8)
    y = x**3 + x
    model = DynamicGMM([1.0, 2.0], n_components=200).fit(np.column_stack([x, y]))
    assert len(model.means) == 200
    for value in (0.2, 0.5, 0.8):
        assert model.regress([value], (0,), (1,))[0] == pytest.approx(value**3 + value, abs=0.02)
        assert model.regress([value**3 + value], (1,), (0,))[0] == pytest.approx(value, abs=0.01)
    before = model.means.copy()
    model.update([0.5, 5.0])  # moves the nearest mean toward the observation
    moved = np.flatnonzero(np.any(model.means != before, axis=1))
    assert len(moved) == 1 and model.means[moved[0], 1] > before[moved[0], 1]


@pytest.fixture(scope="module")
def yu_small():  # noqa: ANN201
    catheter = presets.yu_ablation()
    data = yu_training_data(
        catheter, np.random.default_rng(3), max_tension=8.0, procedures=3, steps=40
    )
    return catheter, data


def test_yu_tracks_square_corners_in_open_space(yu_small) -> None:
    """The paper's protocol on the simulator: steer to each reference until within 2.5 mm.

    Four corners and four mid-sides of a 10 mm square 20 mm off the axis; the final error at
    each must be below the paper's 2.5 mm stopping threshold (the paper's RMSE: 1.379 mm).
    """
    catheter, data = yu_small
    controller = YuController(catheter, data)
    simulator = ContactSimulator(catheter, [], n_links=30, insertion_range=(-0.02, 0.03))
    tip = simulator.solve([0.0]).equilibrium.tip_position
    centre = np.array([0.02, 0.0, 0.148])
    errors = []
    for dx, dy in [(-1, -1), (0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0)]:
        target = centre + 0.005 * np.array([dx, dy, 0.0])
        for _ in range(60):
            tensions, insertion, roll = controller.step(tip, target)
            tip = simulator.solve(tensions, insertion, roll).equilibrium.tip_position
            if np.linalg.norm(tip - target) < 2.5e-3:
                break
        errors.append(np.linalg.norm(tip - target))
    assert max(errors) < 2.5e-3, errors


def test_yu_bad_inputs(yu_small) -> None:
    catheter, data = yu_small
    controller = YuController(catheter, data)
    with pytest.raises(InputError, match="shape"):
        controller.step([0.0, 0.0], [0.02, 0.0, 0.15])
    with pytest.raises(InputError, match="finite"):
        controller.step([0.0, np.nan, 0.15], [0.02, 0.0, 0.15])
    with pytest.raises(MethodLimitError, match="one pull wire"):
        YuController(presets.back2016(), data)
    with pytest.raises(InputError, match="YuTrainingData"):
        YuController(catheter, {"pitch": data.pitch})
    with pytest.raises(InputError, match="no observations"):
        DynamicGMM([1.0, 1.0]).regress([0.1], (0,), (1,))
    with pytest.raises(InputError, match="indices"):
        controller.pitch_model.regress([0.1], (0,), (0,))
    with pytest.raises(InputError, match="max_tension"):
        yu_training_data(catheter, np.random.default_rng(0), max_tension=-1.0)


@pytest.mark.slow
def test_docs_baselines_code_blocks_run() -> None:
    """The python blocks of docs/baselines.md run as written (headless, about 10 s)."""
    pytest.importorskip("sklearn")
    text = (Path(__file__).resolve().parents[1] / "docs" / "baselines.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 3
    for i, code in enumerate(blocks):
        exec(compile(code, f"docs/baselines.md python block {i + 1}", "exec"), {})  # noqa: S102
