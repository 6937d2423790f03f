"""The source papers' methods beside ours, on the same data: one table.

Rows of one scenario see the same frames (the same noise draws); each method gets the inputs
its paper had (``inputs`` column) and nothing more. Data are made by models the methods do not
use: the Cosserat rod of ``tests/references.py`` read through the simulated sensors of
``tests/scenarios.py`` (positions 0.1 mm at 32 points, FBG 0.05 1/m at 32 gratings, tip pose
0.1 mm / 0.5 deg, tensions 1 %), as in ``benchmarks/observer.py``; the controller runs on
``models.ContactSimulator``.

Scenarios:

- planar tip: Yaftian's catheter palpating a phantom, sampled at 33 Hz (the thesis's rate): the
  current ramps 0 -> 0.9 A -> 0.3 A (Eq. 27: up to 1.52 N), the tip meets the phantom at 40 %
  of the peak tension, its force grows to 0.2 N, pushing against the bend with an axial part
  of -0.14 of the lateral. Motor current read with 5 mA noise, tendon displacement with the
  encoder's 1.7e-5 m. The same series scores contact detection (true contact: > 1 mN).
- 3D tip: Back et al.'s catheter (``back_tip_frames`` of the observer benchmark).
- known places: Khan et al.'s 340 mm catheter, 1-3 contacts at fixed, known places, FBG.
- unknown places: the observer benchmark's 1-3 contacts on the 120 mm catheter, FBG + positions.
- square: a 10 mm square 20 mm off the axis of Yu et al.'s catheter, in open space: traced in
  10 s at 100 Hz (RMSE after the first second, as the steering benchmark asks), by our MPC and
  by Yu et al.'s controller on the steering benchmark's plant that differs from the model (4x
  the links, stiffness +20 %, unknown tendon friction, noise, one step of delay;
  ``observer.control.setups.pull_wire_tracking``); Yu's also on a plant equal to the one it
  learned on, and with the paper's protocol (40 points 1 mm apart, each steered until within
  2.5 mm).

Errors: "lat" = RMS of the force error across the true backbone tangent, "tot" = RMS of the
vector error, "|f|" = RMS of the magnitude error (all the learned regressors estimate), in mN;
detection in % of frames right; tracking RMSE in mm. Times: median per estimate (or control
step), wall clock on a shared, loaded machine.

Run: ``python benchmarks/compare.py [--frames N]`` (data generation dominates the run time).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from models import ContactSimulator, presets  # noqa: E402
from observer import ContactObserver, ShapeMeasurement  # noqa: E402
from observer.baselines import (  # noqa: E402
    BackEstimator,
    KhanEstimator,
    LearnedTipForce,
    MotorCurrentModel,
    YaftianEstimator,
    YuController,
    palpation_data,
    palpation_features,
    yu_training_data,
)
from observer.baselines.yaftian_learned import ENCODER_STD, KINDS  # noqa: E402
from tests import scenarios  # noqa: E402
from tests.references import cosserat_rod  # noqa: E402

RATE = 33.0  # [Hz] Yaftian's sampling rate
MOTOR = MotorCurrentModel()


@dataclass
class Row:
    """One cell line of the table."""

    scenario: str
    method: str
    inputs: str
    errors: dict = field(default_factory=dict)  # name -> value (mN, %, mm)
    ms: float = float("nan")
    paper: str = ""
    note: str = ""
    detected: list | None = None  # contact or not, per frame


@dataclass
class PlanarFrame:
    """One 33 Hz sample of the palpation series: rod frame plus motor signals."""

    frame: scenarios.Frame
    current: float  # measured [A]
    displacement: float  # measured tendon displacement [m]
    force: np.ndarray  # true tip force [N]


def rms(values) -> float:  # noqa: ANN001
    return float(np.sqrt(np.mean(np.square(values)))) if len(values) else float("nan")


def only(shape: ShapeMeasurement, what: str) -> ShapeMeasurement:
    """The part of a measurement one sensor gives ("all": all of it)."""
    if what == "all":
        return shape
    if what == "positions":
        return ShapeMeasurement(
            arc_lengths=shape.arc_lengths,
            positions=shape.positions,
            position_std=shape.position_std,
        )
    if what == "fbg":
        return ShapeMeasurement(
            curvature_arc_lengths=shape.curvature_arc_lengths,
            curvatures=shape.curvatures,
            curvature_std=shape.curvature_std,
        )
    return ShapeMeasurement(
        tip_position=shape.tip_position,
        tip_rotation=shape.tip_rotation,
        tip_position_std=shape.tip_position_std,
        tip_rotation_std=shape.tip_rotation_std,
    )


# ---------------------------------------------------------------------------------- data
def palpation_series(n_frames: int, rng: np.random.Generator) -> list[PlanarFrame]:
    """The planar scenario (module docstring), made by the rod."""
    catheter = presets.yaftian()
    solver = scenarios.fine_solver(catheter)
    rise = int(0.6 * n_frames)
    current = np.concatenate(
        [np.linspace(0.0, 0.9, rise), np.linspace(0.9, 0.3, n_frames - rise + 1)[1:]]
    )
    tension = MOTOR.tension(current)
    threshold = 0.4 * tension.max()
    magnitude = 0.2 * np.tanh(2.0 * np.clip(tension - threshold, 0.0, None))
    offset = catheter.tendons[0].offset
    out = []
    for T, F in zip(tension, magnitude, strict=True):
        force = (
            scenarios.tip_force(solver, [T, 0.0], np.array([-1.0, 0.0, -0.14]), F)
            if F > 0
            else np.zeros(3)
        )
        frame = scenarios.simulate(
            catheter,
            [T, 0.0],
            [(catheter.length, force)],
            rng,
            curvatures=True,
            tip_pose=True,
        )
        tangent = frame.tangents[0]
        pulled = offset * np.arctan2(tangent[0], tangent[2])  # planar, inextensible [m]
        out.append(PlanarFrame(frame, 0.0, pulled + rng.normal(scale=ENCODER_STD), force))
    measured = MOTOR.read(tension, rng)
    for sample, i in zip(out, measured, strict=True):
        sample.current = float(i)
    return out


def khan_frames(n_frames: int, rng: np.random.Generator) -> list[scenarios.Frame]:
    """1-3 contacts at fixed places on Khan et al.'s 340 mm passive catheter, FBG."""
    catheter = presets.khan()
    places = (
        (0.15, np.array([0.0, -0.08, 0.0])),
        (0.26, np.array([0.05, 0.04, 0.0])),
        (0.34, np.array([-0.03, 0.0, -0.005])),
    )
    frames = []
    for i in range(n_frames):
        scale = 0.7 + 0.3 * np.cos(0.9 * i)
        contacts = [(s, scale * f) for s, f in places[: 1 + i % 3]]
        frames.append(
            scenarios.simulate(catheter, [], contacts, rng, positions=False, curvatures=True)
        )
    return frames


# ------------------------------------------------------------------------------ scoring
def force_errors(pairs) -> dict:  # noqa: ANN001
    """Lateral, total, magnitude RMS [mN] of (estimate or None, truth, tangent), each (3,)."""
    lateral, total, magnitude = [], [], []
    for estimate, truth, tangent in pairs:
        estimate = np.zeros(3) if estimate is None else estimate
        lateral.append(np.linalg.norm(scenarios.lateral(estimate - truth, tangent)))
        total.append(np.linalg.norm(estimate - truth))
        magnitude.append(np.linalg.norm(estimate) - np.linalg.norm(truth))
    return {"lat": 1e3 * rms(lateral), "tot": 1e3 * rms(total), "|f|": 1e3 * rms(magnitude)}


def timed(function, *args):  # noqa: ANN001, ANN002, ANN202
    start = time.perf_counter()
    result = function(*args)
    return result, time.perf_counter() - start


def tip_force_of(estimate) -> np.ndarray:  # noqa: ANN001
    """Our estimate's tip force (zero without a contact)."""
    return estimate.contacts[0].force if estimate.contacts else np.zeros(3)


def observer_rows(scenario, catheter, frames, sensors, **options) -> list[Row]:  # noqa: ANN001
    rows = []
    for sensor, label in sensors:
        observer = ContactObserver(catheter, **options)
        pairs, times, detected = [], [], []
        for f in frames:
            estimate, seconds = timed(observer.estimate, f.tensions, only(f.shape, sensor))
            times.append(seconds)
            detected.append(bool(estimate.contacts))
            for (s, truth), tangent in zip(f.contacts, f.tangents, strict=True):
                near = min(estimate.contacts, key=lambda c: abs(c.arc_length - s), default=None)
                pairs.append((None if near is None else near.force, truth, tangent))
        row = Row(scenario, "ours (ContactObserver)", label, force_errors(pairs))
        row.ms = 1e3 * float(np.median(times))
        row.detected = detected
        rows.append(row)
    return rows


# ---------------------------------------------------------------------------- scenarios
def planar(n_frames: int, rng: np.random.Generator, learned: list) -> list[Row]:
    series = palpation_series(n_frames, rng)
    frames = [s.frame for s in series]
    catheter = presets.yaftian()
    tip = [catheter.length]
    name = f"planar tip, {len(frames)} frames"
    rows = observer_rows(
        name,
        catheter,
        frames,
        [("positions", "32 positions + T"), ("fbg", "32 FBG + T"), ("tip", "tip pose + T")],
        max_contacts=1,
        contact_locations=tip,
    )
    truth = [(s.force, s.frame.tangents[0]) for s in series]
    yaftian = YaftianEstimator(catheter)
    results = [timed(yaftian.estimate, f.shape.positions, f.tensions) for f in frames]
    row = Row(name, "Yaftian pseudo-inverse", "32 positions + T")
    row.errors = force_errors([(r.force, f, t) for (r, _), (f, t) in zip(results, truth)])
    row.ms = 1e3 * float(np.median([s for _, s in results]))
    row.paper = "RMS 5.2-8.2 mN"
    row.detected = [r.in_contact for r, _ in results]
    rows.append(row)
    back = BackEstimator(catheter)
    results = [timed(back.estimate, f.shape.tip_position, f.tensions) for f in frames]
    row = Row(name, "Back et al. 2016", "tip position + T")
    row.errors = force_errors([(r.force, f, t) for (r, _), (f, t) in zip(results, truth)])
    row.ms = 1e3 * float(np.median([s for _, s in results]))
    row.paper = "11.7 mN, 2.5 ms"
    rows.append(row)
    features = palpation_features(
        [s.current for s in series], [s.displacement for s in series], RATE
    )
    magnitudes = np.array([np.linalg.norm(s.force) for s in series])
    for model in learned:
        (forces, seconds) = timed(model.predict_force, features)
        row = Row(name, f"Yaftian {model.kind}", "I, dI/dt, L, dL/dt")
        row.errors = {"|f|": 1e3 * rms(forces - magnitudes)}
        row.ms = 1e3 * seconds / len(features)
        row.paper = "RMSE 11.8-12.1 mN"
        row.detected = list(model.predict_contact(features))
        rows.append(row)
    row = Row(name, "Khan et al.", "-", note="n/a: a passive catheter (no tendon torques)")
    rows.append(row)
    detection = [detection_row(r, magnitudes > 1e-3) for r in rows if r.detected is not None]
    return rows + detection


def detection_row(row: Row, truth: np.ndarray) -> Row:
    detected = np.array(row.detected, dtype=bool)
    out = Row("contact detection, same series", row.method, row.inputs)
    out.errors = {"right%": 100.0 * float(np.mean(detected == truth))}
    out.ms = row.ms
    if row.method.startswith("Yaftian"):
        out.paper = "89.2 %" if "pseudo" in row.method else "97.0-97.7 %"
    return out


def three_d(n_frames: int, rng: np.random.Generator) -> list[Row]:
    frames = scenarios.back_tip_frames(n_frames, rng, tip_pose=True)
    catheter = scenarios.frictionless(presets.back2016())
    name = f"3D tip, {len(frames)} frames"
    rows = observer_rows(
        name,
        catheter,
        frames,
        [("positions", "32 positions + T"), ("tip", "tip pose + T")],
        max_contacts=1,
        contact_locations=[catheter.length],
    )
    back = BackEstimator(catheter)
    results = [timed(back.estimate, f.shape.tip_position, f.tensions) for f in frames]
    row = Row(name, "Back et al. 2016", "tip position + T", paper="11.7 mN, 2.5 ms")
    row.errors = force_errors(
        [(r.force, f.contacts[0][1], f.tangents[0]) for (r, _), f in zip(results, frames)]
    )
    row.ms = 1e3 * float(np.median([s for _, s in results]))
    rows.append(row)
    rows.append(Row(name, "Yaftian pseudo-inverse", "-", note="n/a: planar model (refuses 3D)"))
    rows.append(Row(name, "Khan et al.", "-", note="n/a: a passive catheter"))
    return rows


def known_places(n_frames: int, rng: np.random.Generator) -> list[Row]:
    frames = khan_frames(n_frames, rng)
    catheter = presets.khan()
    name = f"known places (340 mm), {len(frames)} fr."
    khan = KhanEstimator(catheter)
    ours_pairs: list[list] = [[], []]
    ours_t: list[list] = [[], []]
    missed = [0, 0]
    khan_pairs, khan_t = [], []
    for f in frames:
        places = [s for s, _ in f.contacts]
        for j, present in enumerate((False, True)):
            observer = ContactObserver(
                catheter,
                max_contacts=len(places),
                contact_locations=places,
                contacts_present=present,
            )
            estimate, seconds = timed(observer.estimate, f.tensions, f.shape)
            ours_t[j].append(seconds)
            missed[j] += len(places) - len(estimate.contacts)
            for (s, truth), tangent in zip(f.contacts, f.tangents, strict=True):
                near = min(estimate.contacts, key=lambda c: abs(c.arc_length - s), default=None)
                ours_pairs[j].append((None if near is None else near.force, truth, tangent))
        result, seconds = timed(
            khan.estimate, f.shape.curvature_arc_lengths, f.shape.curvatures, places
        )
        khan_t.append(seconds)
        for k, ((_, truth), tangent) in enumerate(zip(f.contacts, f.tangents, strict=True)):
            khan_pairs.append((result.forces[k], truth, tangent))
    ours = Row(name, "ours (ContactObserver)", "32 FBG + places", force_errors(ours_pairs[0]))
    ours.ms = 1e3 * float(np.median(ours_t[0]))
    ours.note = f"{missed[0]} of {len(khan_pairs)} contacts dropped (the data decide which act)"
    lower = Row(name, "  same, contacts_present", "32 FBG + places", force_errors(ours_pairs[1]))
    lower.ms = 1e3 * float(np.median(ours_t[1]))
    lower.note = f"{missed[1]} dropped (told, as Khan's method assumes, that all are in contact)"
    row = Row(name, "Khan et al.", "32 FBG + places", force_errors(khan_pairs), paper="RMSE 30 mN")
    row.ms = 1e3 * float(np.median(khan_t))
    print("\nKhan et al., relative damping of the least squares on the same frames:")
    for damping in (1e-3, 1e-2, 0.03, 0.1):
        other = KhanEstimator(catheter, damping=damping)
        pairs = []
        for f in frames:
            forces = other.estimate(
                f.shape.curvature_arc_lengths, f.shape.curvatures, [s for s, _ in f.contacts]
            ).forces
            pairs += [(forces[k], c[1], t) for k, (c, t) in enumerate(zip(f.contacts, f.tangents))]
        errors = "  ".join(f"{k} {v:.1f} mN" for k, v in force_errors(pairs).items())
        print(f"  {damping:g}: {errors}" + ("  (default)" if damping == 0.03 else ""))
    return [ours, lower, row]


def unknown_places(n_frames: int, rng: np.random.Generator) -> list[Row]:
    frames = scenarios.multi_contact_frames(n_frames, rng, curvatures=True)
    name = f"unknown places (120 mm), {len(frames)} fr."
    rows = observer_rows(
        name, scenarios.long_catheter(), frames, [("all", "FBG + positions")], max_contacts=3
    )
    rows[0].inputs = "32 FBG + 32 positions + T"
    for method in ("Khan et al.", "Back et al. 2016", "Yaftian pseudo-inverse"):
        rows.append(Row(name, method, "-", note="n/a: contact places must be known / tip only"))
    return rows


# ------------------------------------------------------------------------------ control
def square(t: float, period: float = 10.0) -> np.ndarray:
    """The 10 mm square 20 mm off the axis at 148 mm, traced once per period [m]."""
    corners = 0.005 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]])
    u = (t % period) / period * 4
    k = int(u)
    point = corners[k] + (corners[k + 1] - corners[k]) * (u - k)
    return np.array([0.02 + point[0], point[1], 0.148])


def control(rng: np.random.Generator) -> list[Row]:
    catheter = presets.yu_ablation()
    start = time.process_time()
    data = yu_training_data(catheter, rng, max_tension=8.0)
    training = time.process_time() - start
    simulator = ContactSimulator(catheter, [], n_links=30, insertion_range=(-0.02, 0.03))
    controller = YuController(catheter, data)
    tip = simulator.solve([0.0]).equilibrium.tip_position
    errors, times = [], []
    for k in range(1000):  # 10 s at 100 Hz
        target = square(0.01 * k)
        command = controller.step(tip + rng.normal(scale=1e-4, size=3), target)
        times.append(controller.step_time)
        tip = simulator.solve(*command).equilibrium.tip_position
        if k >= 100:
            errors.append(np.linalg.norm(tip - target))
    name = "square 10 mm, 10 s at 100 Hz"
    row = Row(name, "Yu et al. (DGMM + PI)", "tip position", {"mm": 1e3 * rms(errors)})
    row.ms = 1e3 * float(np.median(times))
    row.paper = "1.379 mm (hardware)"
    row.note = f"max {1e3 * max(errors):.2f} mm; {len(data.pitch)} pitch obs., {training:.0f} s"
    row.note += " (plant = its own model)"
    controller.reset()
    simulator.reset()
    tip = simulator.solve([0.0]).equilibrium.tip_position
    settled = []
    for i in range(40):  # the paper's protocol
        target = square(10.0 * i / 40)
        for _ in range(100):
            command = controller.step(tip + rng.normal(scale=1e-4, size=3), target)
            tip = simulator.solve(*command).equilibrium.tip_position
            if np.linalg.norm(tip - target) < 2.5e-3:
                break
        settled.append(np.linalg.norm(tip - target))
    paper = Row("square, paper's protocol", "Yu et al. (DGMM + PI)", "tip position")
    paper.errors = {"mm": 1e3 * rms(settled)}
    paper.paper = "1.379 +- 0.637 mm"
    paper.note = "each point steered until within 2.5 mm"
    return [*differing_plant_square(), row, paper]


def differing_plant_square() -> list[Row]:
    """Ours and Yu's controller on the steering benchmark's differing plant, same square."""
    from benchmarks.control import run
    from observer.baselines import YuSteering
    from observer.control import setups

    name = "square, differing plant"
    rows = []
    for method in ("ours (MPC)", "Yu et al. (DGMM + PI)"):
        setup = setups.pull_wire_tracking("square", "mpc", duration=10.0)
        inputs = "tensions + tip position"
        if method.startswith("Yu"):
            simulator = setup.simulator
            setup.controller = YuSteering(  # type: ignore[assignment]  # duck-typed
                simulator.catheter, setup.dt, simulator.insertion_range
            )
            inputs = "tip position"
        result, times = run(setup)
        errors = result.tip_errors()[result.times >= 1.0]
        row = Row(name, method, inputs, {"mm": 1e3 * rms(errors)})
        row.ms = 1e3 * float(np.median(times))
        row.paper = "" if method.startswith("ours") else "1.379 mm (hardware)"
        row.note = f"max {1e3 * errors.max():.2f} mm; 4x links, +20 % EI, friction, delay"
        rows.append(row)
    return rows


def yaftian_own_setting(rng: np.random.Generator, n_frames: int = 12) -> None:
    """The pseudo-inverse fed an image's centreline: 100 points, 20 um noise in the plane.

    An image of 600 x 800 pixels over the catheter's field gives about 0.1 mm per pixel; a
    centreline averaged across the 3 mm wide catheter is good to a fraction of a pixel.
    Contact frames only (the thesis's force range, 0.05-0.2 N, tensions 0.6-1.5 N).
    """
    catheter = presets.yaftian()
    section = catheter.sections[0]
    solver = scenarios.fine_solver(catheter)
    s = np.linspace(catheter.length / 100, catheter.length, 100)
    shapes = []
    for k in range(n_frames):
        tension = 0.6 + 0.9 * k / max(n_frames - 1, 1)
        magnitude = 0.05 + 0.15 * ((3 * k) % n_frames) / max(n_frames - 1, 1)
        force = scenarios.tip_force(solver, [tension, 0.0], np.array([-1.0, 0.0, -0.14]), magnitude)
        rod = cosserat_rod(
            catheter.length,
            [(catheter.length, section.bending_stiffness, section.torsional_stiffness)],
            tendons=[
                (t.offset, t.angle, t.anchor, T) for t, T in zip(catheter.tendons, [tension, 0])
            ],
            loads=[(catheter.length, force, np.zeros(3))],
            eval_arc_lengths=s,
        )
        noise = rng.normal(scale=2e-5, size=(100, 3)) * np.array([1.0, 0.0, 1.0])
        shapes.append((rod["positions"] + noise, tension, force, rod["rotations"][-1][:, 2]))
    print("\nYaftian pseudo-inverse, own setting (100-point centreline, 20 um, contact frames):")
    for degree in (3, 4, 5, 6):
        estimator = YaftianEstimator(catheter, degree=degree)
        pairs = [(estimator.estimate(p, [T, 0.0]).force, f, t) for p, T, f, t in shapes]
        errors = force_errors(pairs)
        print(
            f"  degree {degree}: "
            + "  ".join(f"{k} {v:.1f} mN" for k, v in errors.items())
            + "   (thesis: RMS 5.2-8.2 mN of the magnitude)"
        )


# ------------------------------------------------------------------------------ output
def train_learned(rng: np.random.Generator) -> list:
    catheter = presets.yaftian()
    start = time.process_time()
    data = palpation_data(catheter, 40, rng)
    generation = time.process_time() - start
    train, test = data.split(0.2)
    print(
        f"Learned baselines (Yaftian ch. 4): simulated palpation, 40 trials (seeded), "
        f"{len(data.forces)} samples ({100 * data.in_contact.mean():.0f} % in contact), made "
        f"in {generation:.1f} s; {len(train.forces)} train / {len(test.forces)} held out"
    )
    print(f"  {'model':<14} {'train s':>8} {'size kB':>9} {'held-out RMSE mN':>17} {'acc %':>6}")
    models = []
    for kind in KINDS:
        model = LearnedTipForce(kind, seed=0).fit(train)
        error = 1e3 * rms(model.predict_force(test.features) - test.forces)
        accuracy = 100 * np.mean(model.predict_contact(test.features) == test.in_contact)
        print(
            f"  {kind:<14} {model.training_time:8.2f} {model.model_bytes / 1e3:9.1f} "
            f"{error:17.1f} {accuracy:6.1f}"
        )
        models.append(model)
    return models


def figure(value: float) -> str:
    """A number with the digits that matter."""
    return f"{value:.0f}" if value >= 100 else f"{value:.1f}" if value >= 10 else f"{value:.2f}"


def print_table(rows: list[Row]) -> None:
    print(
        f"\n{'scenario':<34} {'method':<24} {'inputs':<27} {'error':<30} {'ms':>7}  "
        f"{'paper':<20} note"
    )
    previous = None
    for row in rows:
        scenario = row.scenario if row.scenario != previous else ""
        previous = row.scenario
        error = "  ".join(f"{k} {figure(v)}" for k, v in row.errors.items()) or "-"
        ms = f"{row.ms:7.3f}" if np.isfinite(row.ms) else f"{'-':>7}"
        print(
            f"{scenario:<34} {row.method:<24} {row.inputs:<27} {error:<30} {ms}  "
            f"{row.paper:<20} {row.note}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20)
    args = parser.parse_args()
    rng = np.random.default_rng(2026)
    learned = train_learned(rng)
    yaftian_own_setting(rng)
    rows = planar(max(3 * args.frames, 30), rng, learned)
    rows += three_d(args.frames, rng)
    rows += known_places(args.frames, rng)
    rows += unknown_places(args.frames, rng)
    rows += control(rng)
    print_table(rows)


if __name__ == "__main__":
    main()
