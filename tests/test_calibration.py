"""Calibration from bench data: simulated trials from known parameters are recovered.

Trial data come from a finer chain (60 links) than the fits use (30 links), with seeded noise;
each test checks the error bound of the issue and that the reported standard deviation
explains the error (|error| < 3 std over several seeds).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from models import (
    Catheter,
    LoadDeflectionTrial,
    ParameterError,
    PointLoad,
    Section,
    Tendon,
    fit_channel_friction,
    fit_motor_constant,
    fit_section_stiffness,
    register_tracker,
    wrap_angle,
)
from models.strain import joint_strain

EI_SHAFT, EI_TIP = 2.0e-3, 7.0e-4  # [N*m^2]
#: Tracked points along the catheter: 20, as a multi-marker camera or an FBG fiber gives.
TRACKED = np.linspace(0.003, 0.06, 20)
#: Tracker noise [m]: 30 um, a stereo camera on a 60 mm catheter.
POSITION_STD = 3e-5
#: (tensions [N], loads) of the trials: tip and body forces in both bending planes, tendons.
CASES = [
    ([0.0, 0.0], [PointLoad(0.06, [0.15, 0.0, 0.0])]),
    ([0.0, 0.0], [PointLoad(0.03, [0.0, 0.3, 0.0])]),
    ([1.0, 0.0], []),
    ([0.0, 0.8], [PointLoad(0.06, [0.0, -0.04, 0.0])]),
    ([0.5, 0.0], [PointLoad(0.025, [-0.1, 0.05, 0.0])]),
    ([0.0, 0.0], [PointLoad(0.06, [0.0, 0.12, 0.0])]),
    ([0.0, 0.0], [PointLoad(0.045, [-0.15, 0.0, 0.0])]),
]


def _catheter(scale: float = 1.0, friction: float = 0.0) -> Catheter:
    ei = (EI_SHAFT * scale, EI_TIP * scale)
    return Catheter(
        length=0.06,
        outer_diameter=3e-3,
        sections=[Section(0.025, ei[0], ei[0] / 1.3), Section(0.035, ei[1], ei[1] / 1.3)],
        tendons=[
            Tendon(offset=1.2e-3, angle=0.3, friction_coefficient=friction),
            Tendon(offset=1.2e-3, angle=2.2, anchor=0.045, friction_coefficient=friction),
        ],
    )


def _trials(rng, std=POSITION_STD, given_std=True, cases=CASES, torsion=False, friction=0.0):
    fine = _catheter(friction=friction).discretize(60, torsion=torsion)
    trials = []
    for tensions, loads in cases:
        eq = fine.solve_statics(tensions, loads)
        noise = 0.0 if rng is None else rng.normal(scale=std, size=(len(TRACKED), 3))
        measured = eq.positions(TRACKED) + noise
        trials.append(
            LoadDeflectionTrial(tensions, loads, TRACKED, measured, std if given_std else None)
        )
    return trials


# ------------------------------------------------------------------------------ stiffness
def test_stiffness_exact_on_noise_free_finer_data():
    estimate = fit_section_stiffness(_catheter(1.5), _trials(None, given_std=False), n_links=30)
    assert estimate.success, estimate.message
    error = estimate.bending_stiffness / [EI_SHAFT, EI_TIP] - 1.0
    # Only the discretization (30 vs 60 links) separates model and data: the PRB chain's
    # lumping shifts the fitted stiffness by 0.16 % here (measured); 0.5 % leaves room for
    # other layouts of the same order, and is 4x below the 2 % asked of noisy data.
    assert np.all(np.abs(error) < 5e-3), error


@pytest.mark.parametrize("seed", range(4))
def test_stiffness_recovered_within_2_percent_with_consistent_std(seed):
    rng = np.random.default_rng(seed)
    estimate = fit_section_stiffness(_catheter(1.5), _trials(rng), n_links=30)
    assert estimate.success, estimate.message
    truth = np.array([EI_SHAFT, EI_TIP])
    error = estimate.bending_stiffness - truth
    assert np.all(np.abs(error) < 0.02 * truth), f"seed {seed}: relative {error / truth}"
    assert np.all(np.abs(error) < 3.0 * estimate.bending_stiffness_std), (
        f"seed {seed}: error {error} vs std {estimate.bending_stiffness_std}"
    )
    # With the noise level given, whitened residuals have unit RMS (20 % for 420 samples).
    assert 0.8 < estimate.residual_rms < 1.2, estimate.residual_rms
    fitted = [section.bending_stiffness for section in estimate.catheter.sections]
    np.testing.assert_allclose(fitted, estimate.bending_stiffness)


def test_stiffness_std_from_residuals_when_noise_unknown():
    rng = np.random.default_rng(11)
    known = fit_section_stiffness(_catheter(1.5), _trials(np.random.default_rng(11)))
    unknown = fit_section_stiffness(_catheter(1.5), _trials(rng, given_std=False))
    # Same minimum, scaled residuals: equal up to the solver's termination (ftol 1e-8).
    np.testing.assert_allclose(unknown.bending_stiffness, known.bending_stiffness, rtol=1e-4)
    # The residual variance estimates the noise from 418 degrees of freedom: within 15 %.
    np.testing.assert_allclose(
        unknown.bending_stiffness_std, known.bending_stiffness_std, rtol=0.15
    )
    assert abs(unknown.residual_rms / POSITION_STD - 1.0) < 0.15


def test_torsional_stiffness_from_twisting_trials():
    # A bent catheter twisted by a tip moment about its base axis, and pushed out of plane.
    cases = [
        ([1.0, 0.0], [PointLoad(0.06, moment=[0.0, 0.0, 2e-3])]),
        ([0.0, 0.8], [PointLoad(0.06, moment=[0.0, 0.0, -2e-3])]),
        ([0.0, 0.0], [PointLoad(0.06, [0.15, 0.0, 0.0])]),
        ([0.0, 0.0], [PointLoad(0.045, [0.0, -0.15, 0.0])]),
        ([1.0, 0.0], [PointLoad(0.04, [0.0, 0.1, 0.0])]),
    ]
    trials = _trials(None, cases=cases, given_std=False, torsion=True)
    estimate = fit_section_stiffness(_catheter(1.3), trials, n_links=30, fit_torsion=True)
    assert estimate.torsional_stiffness_std is not None
    truth = np.array([EI_SHAFT, EI_TIP]) / 1.3
    # Noise-free, 30 vs 60 links: the discretization alone, far below 1 %.
    np.testing.assert_allclose(estimate.torsional_stiffness, truth, rtol=1e-2)
    np.testing.assert_allclose(estimate.bending_stiffness, [EI_SHAFT, EI_TIP], rtol=1e-2)


#: Trials that bend the catheter with each tendon (about 0.4 and 0.8 rad at the tip), for the
#: channel friction, next to the weights of CASES for the stiffness.
PULLS = [
    ([4.0, 0.0], []),
    ([8.0, 0.0], []),
    ([0.0, 4.0], []),
    ([0.0, 8.0], [PointLoad(0.06, [0.0, 0.0, -0.05])]),
]
CHANNEL_FRICTION = 0.15  # [-]


@pytest.mark.parametrize("seed", range(3))
def test_channel_friction_fitted_with_the_stiffness(seed):
    rng = np.random.default_rng(seed)
    trials = _trials(rng, cases=CASES + PULLS, friction=CHANNEL_FRICTION)
    # From a 50 % too stiff catheter without friction.
    estimate = fit_section_stiffness(_catheter(1.5), trials, n_links=30, fit_friction=True)
    assert estimate.success, estimate.message
    assert estimate.channel_friction is not None and estimate.channel_friction_std is not None
    error = estimate.channel_friction - CHANNEL_FRICTION
    assert abs(error) < 0.02, f"seed {seed}: friction {estimate.channel_friction}"
    assert abs(error) < 3.0 * estimate.channel_friction_std + 0.005, (
        f"seed {seed}: error {error} vs std {estimate.channel_friction_std}"
    )
    truth = np.array([EI_SHAFT, EI_TIP])
    stiffness_error = estimate.bending_stiffness / truth - 1.0
    assert np.all(np.abs(stiffness_error) < 0.02), stiffness_error
    fitted = [t.friction_coefficient for t in estimate.catheter.tendons]
    np.testing.assert_allclose(fitted, estimate.channel_friction)
    assert estimate.covariance.shape == (3, 3)


def test_channel_friction_ignored_is_a_biased_stiffness():
    # The same data fitted without the friction: the tendon trials then read as a stiffer tip
    # section (4 % here), and the misfit is far beyond what one parameter more explains
    # by chance (the drop of the squared whitened residuals is chi^2 with 1 degree of
    # freedom under a right model without friction: 25 is five standard deviations).
    trials = _trials(np.random.default_rng(0), cases=CASES + PULLS, friction=CHANNEL_FRICTION)
    without = fit_section_stiffness(_catheter(1.5), trials, n_links=30)
    with_friction = fit_section_stiffness(_catheter(1.5), trials, n_links=30, fit_friction=True)
    assert without.channel_friction is None and without.channel_friction_std is None
    assert without.bending_stiffness[1] / EI_TIP - 1.0 > 0.02, without.bending_stiffness
    n = sum(3 * len(trial.arc_lengths) for trial in trials)
    drop = n * (without.residual_rms**2 - with_friction.residual_rms**2)
    assert drop > 25.0, drop


def test_channel_friction_needs_tendon_trials():
    weights = [case for case in CASES if not any(case[0])]
    trials = _trials(np.random.default_rng(0), cases=weights)
    with pytest.raises(ParameterError, match="channel friction"):
        fit_section_stiffness(_catheter(), trials, fit_friction=True)
    passive = replace(_catheter(), tendons=())
    with pytest.raises(ParameterError, match="no tendons"):
        fit_section_stiffness(passive, trials, fit_friction=True)


def test_stiffness_bad_inputs_name_the_field():
    rng = np.random.default_rng(0)
    trial = _trials(rng)[0]
    with pytest.raises(ParameterError, match="positions: expected shape"):
        LoadDeflectionTrial([0, 0], [], TRACKED, np.zeros((3, 3)))
    with pytest.raises(ParameterError, match="positions: entries must be finite"):
        LoadDeflectionTrial([0, 0], [], TRACKED, np.full((len(TRACKED), 3), np.nan))
    with pytest.raises(ParameterError, match="position_std"):
        LoadDeflectionTrial([0, 0], [], TRACKED, trial.positions, position_std=-1.0)
    with pytest.raises(ParameterError, match=r"trials\[0\]\.tensions"):
        fit_section_stiffness(_catheter(), [replace(trial, tensions=np.zeros(3))])
    with pytest.raises(ParameterError, match="at least one trial"):
        fit_section_stiffness(_catheter(), [])
    mixed = [trial, replace(trial, position_std=None)]
    with pytest.raises(ParameterError, match="position_std: give it for every trial"):
        fit_section_stiffness(_catheter(), mixed)
    # A load on the shaft only, no tension: nothing bends the tip section.
    shaft_only = LoadDeflectionTrial(
        [0.0, 0.0], [PointLoad(0.02, [0.1, 0.0, 0.0])], TRACKED, trial.positions, 1e-4
    )
    with pytest.raises(ParameterError, match=r"identify sections\[1\]\.bending_stiffness"):
        fit_section_stiffness(_catheter(), [shaft_only])
    one_point = LoadDeflectionTrial([1.0, 0.0], [], [0.06], [[0.0, 0.0, 0.06]], 1e-4)
    with pytest.raises(ParameterError, match="3 measured coordinates cannot identify 4"):
        fit_section_stiffness(_catheter(), [one_point], fit_torsion=True)


# ------------------------------------------------------------------------------ motor constant
@pytest.mark.parametrize("seed", range(4))
def test_motor_constant_recovered_within_2_percent(seed):
    # Yaftian's bench: K_m = 0.0169 N*m/A, D_p = 20 mm, 100-900 mA, ATI Mini40 (~5 mN noise).
    rng = np.random.default_rng(seed)
    k_m, diameter, offset = 0.0169, 0.020, 0.03
    current = np.tile(np.linspace(0.1, 0.9, 40), 3)
    tension = 2.0 * k_m * current / diameter + offset + rng.normal(scale=5e-3, size=current.size)
    estimate = fit_motor_constant(current, tension, diameter)
    error = estimate.motor_constant - k_m
    assert abs(error) < 0.02 * k_m, f"seed {seed}: {error / k_m:.2%}"
    assert abs(error) < 3.0 * estimate.motor_constant_std, (error, estimate.motor_constant_std)
    assert abs(estimate.offset - offset) < 3.0 * estimate.offset_std
    # The residual std estimates the 5 mN noise from 118 degrees of freedom: within 20 %.
    assert abs(estimate.residual_std / 5e-3 - 1.0) < 0.2


def test_motor_constant_bad_inputs():
    with pytest.raises(ParameterError, match="tension: expected shape"):
        fit_motor_constant([0.1, 0.2, 0.3], [1.0, 2.0], 0.02)
    with pytest.raises(ParameterError, match="current: entries must be finite"):
        fit_motor_constant([0.1, np.nan, 0.3], [1.0, 2.0, 3.0], 0.02)
    with pytest.raises(ParameterError, match="current: at least 3 samples"):
        fit_motor_constant([0.1, 0.2], [1.0, 2.0], 0.02)
    with pytest.raises(ParameterError, match="distinct currents"):
        fit_motor_constant([0.5] * 5, [1.0] * 5, 0.02)
    with pytest.raises(ParameterError, match="pulley_diameter"):
        fit_motor_constant([0.1, 0.2, 0.3], [1.0, 2.0, 3.0], 0.0)


# ------------------------------------------------------------------------------ friction
def _friction_data(rng, mu=0.1, relative_std=0.01, gain=1.0):
    """Capstan tensions at shapes of the 60-link chain; wrap angles from measured positions."""
    catheter = _catheter()
    chain = catheter.discretize(60, torsion=False)
    # Ten points to the anchor of tendon 2 (0.045 m, where a distal load cell pulls it), 5 mm
    # apart, with 20 um noise, and the direction at the anchor from an EM sensor (5 mrad).
    s = np.linspace(0.0, 0.045, 10)
    proximal, distal, pulling, measured_wrap = [], [], [], []
    for load in (0.5, 1.0, 1.5):
        eq = chain.solve_statics([0.0, 0.0], [PointLoad(0.045, [load, 0.0, 0.0])])
        psi, _, _ = joint_strain(eq.q.reshape(chain.n_links, -1), order=0)
        before = chain.joint_arc_lengths < 0.045
        true_wrap = float(np.sum(np.linalg.norm(psi[before, :2], axis=1)))
        shape = eq.positions(s) + rng.normal(scale=2e-5, size=(len(s), 3))
        shape[0] = 0.0  # the base is the clamp
        end = eq.tangents([0.045])[0] + rng.normal(scale=5e-3, size=3)
        for direction in (True, False):
            for tension in np.linspace(0.2, 1.5, 8):
                sign = 1.0 if direction else -1.0
                noise = 1.0 + rng.normal(scale=relative_std, size=2)
                proximal.append(tension * noise[0])
                distal.append(gain * tension * math.exp(-sign * mu * true_wrap) * noise[1])
                pulling.append(direction)
                measured_wrap.append(wrap_angle(shape, end_tangent=end))
    return np.array(proximal), np.array(distal), np.array(pulling), np.array(measured_wrap)


@pytest.mark.parametrize("seed", range(4))
def test_friction_recovered_within_10_percent(seed):
    rng = np.random.default_rng(seed)
    mu = 0.1
    estimate = fit_channel_friction(*_friction_data(rng, mu))
    error = estimate.friction_coefficient - mu
    assert abs(error) < 0.1 * mu, f"seed {seed}: {error / mu:.1%}"
    assert abs(error) < 3.0 * estimate.friction_coefficient_std, (
        error,
        estimate.friction_coefficient_std,
    )


def test_friction_with_an_unknown_gain_between_the_load_cells():
    # A 3 % gain error between the cells: the hysteresis still identifies mu and the gain.
    estimate = fit_channel_friction(
        *_friction_data(np.random.default_rng(5), 0.1, gain=1.03), fit_gain=True
    )
    assert abs(estimate.friction_coefficient / 0.1 - 1.0) < 0.1
    assert abs(estimate.log_gain - math.log(1.03)) < 0.01  # 1 % of gain: 10x the noise's std


def test_wrap_angle_of_a_circular_arc():
    # Points on an arc of 1 rad: chords from the base tangent turn by 1 rad minus half the last
    # chord's turn (1/40 / 2), the bias the docstring states; with the end tangent, 1 rad.
    angles = np.linspace(0.0, 1.0, 41)
    points = np.stack([1.0 - np.cos(angles), np.zeros(41), np.sin(angles)], axis=1)
    assert abs(wrap_angle(points) - (1.0 - 0.5 / 40)) < 1e-12
    end = [math.sin(1.0), 0.0, math.cos(1.0)]
    assert abs(wrap_angle(points, end_tangent=end) - 1.0) < 1e-12
    with pytest.raises(ParameterError, match="consecutive points must differ"):
        wrap_angle(np.zeros((3, 3)))


def test_friction_bad_inputs():
    good = np.ones(4), np.ones(4) * 0.9, np.array([True, False, True, False]), np.ones(4)
    with pytest.raises(ParameterError, match="pulling: expected 4 bools"):
        fit_channel_friction(*good[:2], [1, 0, 1, 0], good[3])
    with pytest.raises(ParameterError, match="distal_tension: tensions must be > 0"):
        fit_channel_friction(good[0], -good[1], *good[2:])
    with pytest.raises(ParameterError, match="wrap_angles: expected shape"):
        fit_channel_friction(*good[:3], np.ones(3))
    with pytest.raises(ParameterError, match="do not identify the friction"):
        fit_channel_friction(*good[:3], np.zeros(4))
    with pytest.raises(ParameterError, match="pulling and releasing"):
        fit_channel_friction(*good[:2], np.ones(4, dtype=bool), good[3], fit_gain=True)


# ------------------------------------------------------------------------------ registration
def test_registration_recovers_the_transform_with_consistent_std():
    # The rest shape and two shapes bent by tip weights in x and y (in the base frame), seen by
    # a tracker 0.2 m away; tracker noise 0.1 mm on 60 points.
    chain = _catheter().discretize(60)
    s = np.linspace(0.0, 0.06, 20)
    base_points = np.vstack(
        [
            chain.solve_statics([0.0, 0.0], []).positions(s),
            chain.solve_statics([0.0, 0.0], [PointLoad(0.06, [0.3, 0.0, 0.0])]).positions(s),
            chain.solve_statics([0.0, 0.0], [PointLoad(0.06, [0.0, 0.3, 0.0])]).positions(s),
        ]
    )
    normalized = []
    for seed in range(30):
        rng = np.random.default_rng(seed)
        rotation = Rotation.random(random_state=seed)
        translation = rng.normal(scale=0.2, size=3)
        # tracker = R^T (base - t), measured with noise
        tracker = (base_points - translation) @ rotation.as_matrix()
        tracker += rng.normal(scale=1e-4, size=tracker.shape)
        result = register_tracker(tracker, base_points)
        rotation_error = (
            Rotation.from_matrix(result.rotation_tracker_to_base) * rotation.inv()
        ).as_rotvec()
        translation_error = result.translation - translation
        # Stated bounds for this layout and noise: 10 mrad (3.5 std about the catheter's axis,
        # which 6 mm of bending resolves worst; 0.7 mrad about the others), and 0.5 mm on the
        # registered catheter points (the rotation error over their 60 mm; the translation
        # itself carries the rotation error times the tracker's distance).
        assert np.linalg.norm(rotation_error) < 1e-2, (seed, rotation_error)
        exact = (base_points - translation) @ rotation.as_matrix()
        mapped_error = np.linalg.norm(result.to_base(exact) - base_points, axis=1)
        assert np.max(mapped_error) < 5e-4, (seed, np.max(mapped_error))
        normalized.append(rotation_error / result.rotation_std)
        normalized.append(translation_error / result.translation_std)
    normalized = np.abs(np.concatenate(normalized))
    # 180 draws: a Gaussian exceeds 4 std in 1 % of such sets.
    assert np.all(normalized < 4.0), normalized.max()
    # ... and the std is not inflated: the normalized errors have RMS near 1 (the translation
    # errors follow the rotation errors, leaving about 90 independent draws: RMS within 0.75-1.25
    # is 3 of its standard deviations; 300 seeds gave 0.98-1.00 per component).
    assert 0.75 < float(np.sqrt(np.mean(normalized**2))) < 1.25


def test_registration_exact_on_noise_free_points():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(5, 3))
    rotation = Rotation.random(random_state=2).as_matrix()
    result = register_tracker(points, points @ rotation.T + [0.1, 0.2, 0.3], position_std=1e-4)
    np.testing.assert_allclose(result.rotation_tracker_to_base, rotation, atol=1e-12)
    np.testing.assert_allclose(result.translation, [0.1, 0.2, 0.3], atol=1e-12)
    assert np.linalg.det(result.rotation_tracker_to_base) > 0.0


def test_registration_bad_inputs():
    with pytest.raises(ParameterError, match="position_in_base: expected shape"):
        register_tracker(np.zeros((4, 3)), np.zeros((3, 3)))
    with pytest.raises(ParameterError, match="position_in_tracker: entries must be finite"):
        register_tracker(np.full((4, 3), np.nan), np.zeros((4, 3)))
    with pytest.raises(ParameterError, match="at least 3 points"):
        register_tracker(np.eye(3)[:2], np.eye(3)[:2])
    line = np.outer(np.arange(5.0), [1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match="collinear"):
        register_tracker(line, line)
