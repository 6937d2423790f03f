"""Steering in closed loop: tip tracking, force regulation, constraints, speed; MPC vs baselines.

Every run is a closed loop against a plant that differs from the controller's model (4x the
links, bending stiffness +20 %, tendon channel friction the controller does not know, 1 %
tension noise on the actuators and the readings, 0.1 mm / 0.05 1/m sensor noise, one step of
delay; :mod:`observer.control.setups`). Figures are counted after the settle time (1 s for
tracking, 0.5 s for force regulation; the step from free space counts from the start). Each
controller is checked at every step: tensions, insertion within their bounds and rates, the
plant's true contact force below the limit. The speed table times one controller step
(linearization + QP) with ``time.thread_time`` (CPU time of this thread, so other processes'
time is not counted), median, 99th percentile and largest, in free space per QP backend and in
contact (force regulation, the vessel). Run on one core::

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/control.py

``--quick`` runs shortened versions (a smoke test, not the figures).

Baselines: the resolved-rate (Jacobian) controller with the same model and feedback is
always run. Another baseline (e.g. the seed-003 Gaussian-mixture kinematics with a PI loop)
is added as a row by registering a factory in :data:`BASELINES`: ``name -> callable(setup)
returning a controller`` with ``step(tensions, shape, insertion, roll, target, estimate)``
and ``horizon`` like :class:`observer.SteeringMPC`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# The package, not this folder's observer.py benchmark, when run as a script.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from observer.baselines import YuSteering  # noqa: E402
from observer.control import setups  # noqa: E402
from observer.control.loop import LoopResult  # noqa: E402

#: Perforation risk above this contact force [N]: the limit every controller is checked against.
CLINICAL_FORCE_LIMIT = 0.4

#: Extra baseline controllers: name -> factory(setup) -> controller (see the docstring).
BASELINES: dict[str, Callable] = {}


class Timed:
    """A controller whose steps are timed in CPU time of this thread."""

    def __init__(self, controller) -> None:  # noqa: ANN001
        self.controller = controller
        self.horizon = controller.horizon
        self.times: list[float] = []

    def step(self, *args, **kwargs):  # noqa: ANN002, ANN003, ANN201
        """The controller's step, timed."""
        start = time.thread_time()
        command = self.controller.step(*args, **kwargs)
        self.times.append(time.thread_time() - start)
        return command


def pull_wire_table(quick: bool) -> None:
    print("\nYu et al.'s set-up: one pull wire, insertion and roll (yu_ablation), a 10 mm square")
    print("20 mm off the axis in 10 s at 100 Hz; the seed-003 scheme (Gaussian-mixture kinematics")
    print("learned on the plant, PI loop) next to ours; figures after the first second")
    header = (
        f"{'path':>6} | {'controller':>10} | {'RMSE [mm]':>9} {'max [mm]':>8} | "
        f"{'step med/p99 [ms]':>17} | {'constraints':>12}"
    )
    print(header)
    print("-" * len(header))
    for kind in ("mpc", "jacobian", "yu (003)"):
        setup = setups.pull_wire_tracking(
            "square", "mpc" if kind == "yu (003)" else kind, duration=2.0 if quick else 10.0
        )
        if kind == "yu (003)":
            simulator = setup.simulator  # Yu's kinematics are learned on the plant itself
            setup.controller = YuSteering(  # type: ignore[assignment]  # duck-typed
                simulator.catheter, setup.dt, simulator.insertion_range, setup.controller.horizon
            )
        result, times = run(setup)
        errors = result.tip_errors()[result.times >= 1.0]
        ok, why = constraints_hold(setup, result)
        print(
            f"{'square':>6} | {kind:>10} | {1e3 * np.sqrt(np.mean(errors**2)):9.3f} "
            f"{1e3 * errors.max():8.3f} | "
            f"{1e3 * np.median(times):7.2f} {1e3 * np.percentile(times, 99):9.2f} | {why:>12}"
        )


#: Length of the vessel runs [s]: the target at 5 mm/s from 15 mm above the exit reaches the
#: bend at 1 s, 30 mm (143 degrees) into its 180-degree arc at 7 s, its end at 8.5 s. Beyond
#: 7 s the plant's body forces exceed the 0.4 N limit (0.43-0.58 N; see docs/control.md).
VESSEL_DURATION = 7.0


def vessel_table(
    quick: bool, only_seed: int | None = None, only_cases: list[str] | None = None
) -> None:
    print("\nNavigation through the curved vessel (models.scenarios.vessel_insertion: Back")
    print("et al.'s catheter, a 12 mm bend, lumen 2.5 mm wider than the catheter, wall friction")
    print("0.1); the tip's target along the centreline at 5 mm/s while the controller inserts and")
    print("steers, contacts from the observer (Yu et al.: 1.909 mm RMSE in a simulated aorta);")
    print("figures after 0.5 s ('to 5 s': the straight part and 20 mm of the arc); both")
    print("controllers linearize about the measured shape (effective tension gains, 'gain': the")
    print("common one at the end) and filter the observer's contacts (ContactSmoothing);")
    print("'no gains': linearized at the commanded inputs; 'unfiltered': each frame's contacts")
    print("as they are; 'distal only': the body contacts left out of the prediction; the plan")
    print("keeps 0.10 N below the limit (force_margin) and each contact's force 2 scatters of")
    print("its track below that (force_backoff; none unfiltered); 'force max': the plant's")
    print("largest patch (contacts within 1 mm summed: its 0.3 mm samples split one contact)")
    header = (
        f"{'controller':>21} | {'seed':>4} | {'run [s]':>7} | {'RMSE [mm]':>9} {'max [mm]':>8} "
        f"{'to 5 s':>6} | {'force max [N]':>13} | {'body contacts':>13} | {'gain':>5} | "
        f"{'step med/p99 [ms]':>17} | {'plant':>16} | {'constraints':>12}"
    )
    print(header)
    print("-" * len(header))
    long = 1.5 if quick else VESSEL_DURATION
    short = 1.5 if quick else 5.0
    seeds = (0,) if quick else (0, 1, 2)
    if only_seed is not None:
        seeds = (only_seed,)
    cases = [
        *[("mpc", {}, seed, long) for seed in seeds],
        *[("jacobian", {}, seed, long) for seed in seeds],
        *[
            ("mpc, no gains", {"tension_calibration": None}, 0, long),
            ("mpc, unfiltered", {"contact_smoothing": None}, 0, short),
            ("mpc, distal only", {"body_contacts": False}, 0, short),
        ][: 3 if only_seed in (None, 0) else 0],
    ]
    if only_cases:
        cases = [case for case in cases if case[0] in only_cases]
    for name, options, seed, duration in cases:
        kind = name.split(",")[0]
        setup = setups.vessel_navigation(kind, duration=duration, **options)
        counter = BodyCount(setup.controller)
        setup.controller = counter  # type: ignore[assignment]  # duck-typed
        result, times = run(setup, seed)
        ok, why = constraints_hold(setup, result)
        setup.controller = counter.controller
        counted = result.times >= setup.settle_time
        errors = result.tip_errors()[counted]
        early = result.tip_errors()[counted & (result.times < 5.0)]
        failure = result.plant_failure
        plant = "all steps" if failure is None else f"failed at {failure.time:.2f} s"
        gains = getattr(setup.controller, "_mpc", setup.controller).tension_gains
        gain = "-" if gains is None else f"{gains.common:5.3f}"
        print(
            f"{name:>21} | {seed:>4} | {duration:7.1f} | {1e3 * np.sqrt(np.mean(errors**2)):9.3f} "
            f"{1e3 * errors.max():8.3f} {1e3 * np.sqrt(np.mean(early**2)):6.3f} | "
            f"{result.max_contact_forces.max():13.3f} | {np.mean(counter.counts):13.2f} | "
            f"{gain:>5} | "
            f"{1e3 * np.median(times):7.2f} {1e3 * np.percentile(times, 99):9.2f} | "
            f"{plant:>16} | {why:>12}"
        )


class BodyCount:
    """Counts the body contacts that enter the controller's prediction each step."""

    def __init__(self, controller) -> None:  # noqa: ANN001
        self.controller = controller
        self.horizon = controller.horizon
        self.layout = controller.layout
        # The baseline's limit is its inner model's: the plant's force is checked for both.
        self.force_limit = getattr(controller, "_mpc", controller).force_limit
        self.counts: list[int] = []

    def step(self, *args, **kwargs):  # noqa: ANN002, ANN003, ANN201
        """The controller's step; the number of body contacts its linearization held."""
        command = self.controller.step(*args, **kwargs)
        model = getattr(self.controller, "_mpc", self.controller)
        body = model.last_linearization.body if model.last_linearization is not None else None
        self.counts.append(0 if body is None else len(body.normals))
        return command


def constraints_hold(setup: setups.ClosedLoopSetup, result: LoopResult) -> tuple[bool, str]:
    """Bounds and rates of every command, and the plant's force below the limit."""
    layout = setups_layout(setup)
    n_t = layout.n_tendons
    columns = [result.commands[:, :n_t]]
    if layout.use_insertion:
        columns.append(result.commands[:, n_t : n_t + 1])
    u = np.hstack(columns)
    lower, upper = layout.lower[: u.shape[1]], layout.upper[: u.shape[1]]
    rate = layout.rate[: u.shape[1]] * setup.dt
    problems = []
    if np.any(u < lower - 1e-9) or np.any(u > upper + 1e-9):
        problems.append("bounds")
    if np.any(np.abs(np.diff(u, axis=0)) > rate * (1 + 1e-6) + 1e-12):
        problems.append("rates")
    # The controller's own limit (the resolved-rate baseline keeps it in its model), or the
    # clinical one for a controller without a force limit (Yu et al.'s).
    model = getattr(setup.controller, "_mpc", setup.controller)
    limit = getattr(model, "force_limit", CLINICAL_FORCE_LIMIT)
    if np.any(result.max_contact_forces > limit):
        problems.append(f"force {result.max_contact_forces.max():.3f} N")
    return not problems, ", ".join(problems) or "all hold"


def setups_layout(setup: setups.ClosedLoopSetup):  # noqa: ANN201
    controller = setup.controller
    return controller.layout


def run(setup: setups.ClosedLoopSetup, rng_seed: int = 0) -> tuple[LoopResult, list[float]]:
    """Run one setup with a timed controller."""
    timed = Timed(setup.controller)
    original = setup.controller
    setup.controller = timed  # type: ignore[assignment]  # duck-typed controller
    try:
        result = setup.run(np.random.default_rng(rng_seed))
    finally:
        setup.controller = original
    return result, timed.times


def co_contraction(result: LoopResult, n_t: int) -> float:
    """Largest tension of the slacker tendon of the antagonistic pairs (0/1, 2/3) [N]."""
    T = result.commands[:, :n_t]
    pairs = [(0, 1), (2, 3)][: n_t // 2]
    return max(float(np.max(np.minimum(T[:, i], T[:, j]))) for i, j in pairs)


def tracking_table(quick: bool) -> None:
    print("\nFree-space tip tracking: Back et al.'s catheter, 10 mm path in 10 s at 100 Hz")
    print("(seed 003, Yu et al.: 1.379 mm RMSE on hardware); figures after the first second")
    header = (
        f"{'path':>6} | {'controller':>10} | {'RMSE [mm]':>9} {'max [mm]':>8} | "
        f"{'co-contr. [N]':>13} | {'step med/p99 [ms]':>17} | {'constraints':>12}"
    )
    print(header)
    print("-" * len(header))
    duration = 2.0 if quick else 10.0
    for shape in ("square", "circle"):
        for kind in (*setups.CONTROLLERS, *BASELINES):
            setup = setups.tip_tracking(
                shape, kind if kind in setups.CONTROLLERS else "mpc", duration=duration
            )
            if kind in BASELINES:
                setup.controller = BASELINES[kind](setup)
            result, times = run(setup)
            errors = result.tip_errors()[result.times >= 1.0]
            ok, why = constraints_hold(setup, result)
            print(
                f"{shape:>6} | {kind:>10} | {1e3 * np.sqrt(np.mean(errors**2)):9.3f} "
                f"{1e3 * errors.max():8.3f} | {co_contraction(result, 4):13.2e} | "
                f"{1e3 * np.median(times):7.2f} {1e3 * np.percentile(times, 99):9.2f} | "
                f"{why:>12}"
            )


def force_cases(quick: bool) -> list[tuple[str, dict]]:
    duration = 1.5 if quick else 3.0
    return [
        ("rigid wall", dict(duration=duration)),
        (
            "300 N/m, assumed 150",
            dict(duration=duration, wall_stiffness=300.0, assumed_stiffness=150.0),
        ),
        (
            "300 N/m, assumed 600",
            dict(duration=duration, wall_stiffness=300.0, assumed_stiffness=600.0),
        ),
        ("step: 1 mm away", dict(duration=1.0 if quick else 1.5, amplitude=0.0, approach_gap=1e-3)),
    ]


def force_table(quick: bool) -> None:
    print("\nForce regulation: Yaftian's catheter, hold 0.2 N on a wall moving 5 mm at 1 Hz")
    print("(Kesner & Howe: 0.11 N RMS on hardware); force from the contact observer only,")
    print("errors against the plant's true force along the wall normal; limit 0.4 N")
    header = (
        f"{'case':>21} | {'controller':>10} | {'RMSE [N]':>8} {'max [N]':>7} {'min [N]':>7} | "
        f"{'est. err [N]':>12} | {'step med [ms]':>13} | {'constraints':>12}"
    )
    print(header)
    print("-" * len(header))
    for name, options in force_cases(quick):
        for kind in (*setups.CONTROLLERS, *BASELINES):
            setup = setups.force_regulation(
                kind if kind in setups.CONTROLLERS else "mpc", **options
            )
            if kind in BASELINES:
                setup.controller = BASELINES[kind](setup)
            result, times = run(setup)
            counted = result.times >= setup.settle_time
            normal = setup.normal
            true = result.true_forces @ normal
            errors = (true - 0.2)[counted]
            estimated = result.estimated_forces @ normal
            estimate_error = np.nanmean(np.abs(estimated - true)[counted])
            ok, why = constraints_hold(setup, result)
            print(
                f"{name:>21} | {kind:>10} | {np.sqrt(np.mean(errors**2)):8.4f} "
                f"{true[counted].max():7.3f} {true[counted].min():7.3f} | {estimate_error:12.4f} | "
                f"{1e3 * np.median(times):13.2f} | {why:>12}"
            )


def observability_table(quick: bool) -> None:
    """The observer's force along the wall normal while the catheter presses and releases."""
    from observer.control.loop import read_sensors

    print("\nWhy the force wall is frictionless: the observer's error of the force along the")
    print("normal, the force set-up's still wall, insertion 0 -> 2 mm -> 0 (quasi-static)")
    header = (
        f"{'friction':>8} | {'largest error [N]':>17} {'mean error [N]':>14} | {'forces [N]':>12}"
    )
    print(header)
    print("-" * len(header))
    sweep = np.concatenate(
        [np.linspace(0, 2e-3, 5 if quick else 9), np.linspace(2e-3, 0, 5 if quick else 9)]
    )
    for mu in (0.0, 0.05, 0.2):
        setup = setups.force_regulation(amplitude=0.0, friction_coefficient=mu)
        rng = np.random.default_rng(1)
        errors, forces = [], []
        for insertion in sweep:
            state = setup.simulator.solve([1.0, 0.0], insertion=insertion)
            shape, readings = read_sensors(state, 16, setup.differences, rng)
            estimate = setup.observer.estimate(readings.tensions, shape, insertion=insertion)
            found = estimate.contacts[-1].force if estimate.contacts else np.zeros(3)
            true = state.total_contact_force
            errors.append(abs(float((found - true) @ setup.normal)))
            forces.append(float(true @ setup.normal))
        print(
            f"{mu:8.2f} | {max(errors):17.4f} {np.mean(errors):14.4f} | "
            f"{min(forces):5.3f}-{max(forces):5.3f}"
        )


class ContactTimed(Timed):
    """A timed controller that also notes whether each step predicted with contacts."""

    def __init__(self, controller) -> None:  # noqa: ANN001
        super().__init__(controller)
        self.layout = controller.layout
        self.force_limit = controller.force_limit
        self.in_contact: list[bool] = []

    def step(self, *args, **kwargs):  # noqa: ANN002, ANN003, ANN201
        """The controller's step, timed; whether its linearization held a contact."""
        command = super().step(*args, **kwargs)
        lin = self.controller.last_linearization
        self.in_contact.append(lin is not None and (lin.contact or lin.body) is not None)
        return command


def speed_table(quick: bool) -> None:
    import qpsolvers

    print("\nController step (linearization + QP), horizon 10: free space (square tracking, per")
    print("backend) and in contact (force regulation on the rigid moving wall: the distal")
    print("contact's force response and its limit; the vessel: body contacts held, their")
    print("limits, insertion); CPU time of the thread over the steps of one closed-loop run")
    print("(the plant's solve between steps; the machine may be loaded); steps 'contact': those")
    print("whose prediction held a contact; QP: wall time of the backend's call")
    header = (
        f"{'case':>19} | {'steps':>7} {'n':>4} | {'backend':>7} | {'links':>5} | "
        f"{'step med [ms]':>13} {'p99 [ms]':>8} {'max [ms]':>8} | "
        f"{'QP med [ms]':>11} {'p99 [ms]':>8}"
    )
    print(header)
    print("-" * len(header))
    backends = [b for b in ("osqp", "daqp", "proxqp", "quadprog", "clarabel", "piqp")]
    tracking = 0.5 if quick else 2.0
    cases: list[tuple[str, str, int, Callable[[], setups.ClosedLoopSetup]]] = [
        (
            "free space (square)",
            b,
            links,
            lambda b=b, links=links: setups.tip_tracking(
                "square", duration=tracking, qp_solver=b, n_links=links
            ),
        )
        for b, links in [(b, 50) for b in backends if b in qpsolvers.available_solvers]
        + [("daqp", 30)]
    ]
    cases += [
        (
            "force regulation",
            "daqp",
            50,
            lambda: setups.force_regulation(duration=1.0 if quick else 3.0),
        ),
        ("vessel", "daqp", 50, lambda: setups.vessel_navigation(duration=1.0 if quick else 5.0)),
    ]
    for name, backend, links, build in cases:
        setup = build()
        timed = ContactTimed(setup.controller)
        setup.controller = timed  # type: ignore[assignment]  # duck-typed controller
        result = setup.run(np.random.default_rng(0))
        times, qp = np.array(timed.times), np.asarray(result.qp_times)  # qp: backend wall time
        rows = [("all", np.ones(len(times), dtype=bool))]
        if "free" not in name:
            rows.append(("contact", np.array(timed.in_contact)))
        for label, chosen in rows:
            if not np.any(chosen):
                continue
            step_ms = 1e3 * times[chosen]
            qp_ms = 1e3 * qp[chosen]
            print(
                f"{name:>19} | {label:>7} {int(chosen.sum()):4d} | {backend:>7} | {links:5d} | "
                f"{np.median(step_ms):13.3f} {np.percentile(step_ms, 99):8.3f} "
                f"{step_ms.max():8.3f} | {np.median(qp_ms):11.3f} {np.percentile(qp_ms, 99):8.3f}"
            )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    parser.add_argument(
        "--only",
        choices=("tracking", "pullwire", "vessel", "force", "speed", "observability"),
        help="one of the tables",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=None,
        help="the vessel table's rows of this noise seed only (to run them in parallel)",
    )
    parser.add_argument(
        "--case",
        action="append",
        default=None,
        help="the vessel table's rows of this controller name only (repeatable)",
    )
    args = parser.parse_args(argv)
    start = time.perf_counter()
    if args.only in (None, "speed"):
        speed_table(args.quick)
    if args.only in (None, "tracking"):
        tracking_table(args.quick)
    if args.only in (None, "tracking", "pullwire"):
        pull_wire_table(args.quick)
    if args.only in (None, "vessel"):
        vessel_table(args.quick, args.seed, args.case)
    if args.only in (None, "force"):
        force_table(args.quick)
    if args.only in (None, "observability"):
        observability_table(args.quick)
    print(f"\ntotal {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
