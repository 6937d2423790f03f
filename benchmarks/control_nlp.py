"""The NLP variant of the steering MPC next to the QP one: speed and prediction accuracy.

For moves of growing size from a deflected catheter (free space, one step of each
controller after a reset, then repeated steps with the same measurement for the timing),
the table prints the CPU time of a controller step (``time.thread_time``, median; the
machine may be loaded), the largest error over the horizon of the predicted tip against
the statics of a 4x finer chain at the predicted inputs, and the difference of the two
first commands. The NLP's first call also builds its problem (printed apart). Run on one
core::

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/control_nlp.py

A second table runs a free-space step in closed loop with either prediction (the same plant,
noise and seed). ``--quick`` runs fewer repetitions, one chain and a shorter loop (a smoke
test, not the figures). :func:`nlp_table` and :func:`closed_loop_table` are what another
benchmark may call to add these rows.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from models import ContactSimulator, Environment, StaticsSolver, presets  # noqa: E402
from observer import ShapeMeasurement, SteeringMPC, TipTarget  # noqa: E402
from observer.control.loop import (  # noqa: E402
    PlantDifferences,
    Reference,
    controller_catheter,
    plant_catheter,
    run_closed_loop,
)

#: Moves of the tip target from the current tip [m] (lateral, and a little along the axis).
MOVES = (0.3e-3, 3e-3, 10e-3)


def _shape(length: float, tip: np.ndarray) -> ShapeMeasurement:
    return ShapeMeasurement(
        arc_lengths=[0.02, length], positions=[[0.0, 0.0, 0.02], tip], position_std=1e-4
    )


def _case(mpc: SteeringMPC, plant: StaticsSolver, u, tip, goal, repeats: int):  # noqa: ANN001, ANN202
    """First command, largest prediction error against the plant [m], step times [s]."""
    shape = _shape(mpc.catheter.length, tip)
    target = TipTarget(position=goal)
    mpc.reset()
    first = mpc.step(u, shape, target=target)
    trajectory = np.maximum(first.inputs_trajectory, 0.0)
    truth = np.array([plant.solve(v).tip_position for v in trajectory])
    error = float(np.max(np.linalg.norm(first.predicted_tip_positions - truth, axis=1)))
    times = []
    for _ in range(repeats):
        start = time.thread_time()
        mpc.step(u, shape, target=target)
        times.append(time.thread_time() - start)
    return first, error, times


def nlp_table(quick: bool) -> None:
    """Print the NLP against the QP: step time, prediction error, first-command difference."""
    catheter = controller_catheter(presets.back2016())
    u = np.array([0.2, 0.0, 0.1, 0.0])  # [N]: deflected, one tendon of each pair
    repeats = 3 if quick else 10
    print("\nSteering MPC: the NLP (PRB statics in IPOPT) next to the QP (linearized), horizon 10")
    print("free space, one step from a deflected catheter; CPU time of the thread (median);")
    print("prediction error: largest over the horizon against a 4x finer chain's statics")
    header = (
        f"{'links':>5} | {'move [mm]':>9} | {'QP step [ms]':>12} {'NLP step [ms]':>13} "
        f"{'NLP iter':>8} | {'QP pred err [um]':>16} {'NLP pred err [um]':>17} | "
        f"{'|dT| [mN]':>9}"
    )
    print(header)
    print("-" * len(header))
    for links in (20,) if quick else (20, 50):
        settings = dict(n_links=links, horizon=10, dt=0.01, tension_rate=100.0, qp_solver="daqp")
        qp = SteeringMPC(catheter, **settings)
        nlp = SteeringMPC(catheter, prediction="nlp", **settings)
        plant = StaticsSolver(catheter.discretize(4 * links))
        tip = plant.solve(u).tip_position
        build = time.thread_time()
        nlp.step(u, _shape(catheter.length, tip), target=TipTarget(position=tip))
        build = time.thread_time() - build
        for move in MOVES:
            goal = tip + move * np.array([-1.0, 0.5, -0.1])
            q_first, q_error, q_times = _case(qp, plant, u, tip, goal, repeats)
            n_first, n_error, n_times = _case(nlp, plant, u, tip, goal, repeats)
            assert nlp.nlp is not None
            difference = float(np.max(np.abs(n_first.tensions - q_first.tensions)))
            print(
                f"{links:5d} | {1e3 * move:9.1f} | {1e3 * np.median(q_times):12.2f} "
                f"{1e3 * np.median(n_times):13.1f} {nlp.nlp.iterations:8d} | "
                f"{1e6 * q_error:16.2f} {1e6 * n_error:17.2f} | {1e3 * difference:9.2f}"
                f"   ({q_first.status}, {n_first.status})"
            )
        print(f"{links:5d} | NLP build (first call, CPU): {build:.1f} s")


def closed_loop_table(quick: bool) -> None:
    """Print the free-space step in closed loop with either prediction (same plant and noise)."""
    catheter = controller_catheter(presets.back2016())
    differences = PlantDifferences(links_factor=2, stiffness_factor=0.8)
    goal = StaticsSolver(catheter.discretize(20)).solve([0.25, 0.0, 0.1, 0.0]).tip_position
    steps = 30 if quick else 60
    print("\nClosed loop: a 13 mm step in free space, 20-link controller, plant 2x the links,")
    print("20 % softer, channel friction, 1 % tension and 0.1 mm sensor noise, one step of delay")
    header = (
        f"{'prediction':>10} | {'RMSE last 20 [mm]':>17} {'max after 0.2 s [mm]':>20} | "
        f"{'step med [ms]':>13} {'p90 [ms]':>8} | statuses"
    )
    print(header)
    print("-" * len(header))
    for prediction in ("linear", "nlp"):
        plant = ContactSimulator(
            plant_catheter(presets.back2016(), differences), Environment([]), 40
        )
        mpc = SteeringMPC(
            catheter, n_links=20, delay=differences.delay, prediction=prediction, qp_solver="daqp"
        )
        mpc.step(  # the NLP's problem is built here, outside the timed loop
            np.zeros(4),
            _shape(catheter.length, np.array([0.0, 0.0, catheter.length])),
            target=TipTarget(position=goal),
        )
        mpc.reset()
        result = run_closed_loop(
            plant,
            mpc,
            Reference(position=lambda t: goal),
            steps,
            differences=differences,
            rng=np.random.default_rng(0),
        )
        errors = result.tip_errors()
        times = 1e3 * result.step_times  # wall time of the step (the machine may be loaded)
        counts = {s.value: result.statuses.count(s) for s in dict.fromkeys(result.statuses)}
        print(
            f"{prediction:>10} | {1e3 * np.sqrt(np.mean(errors[-20:] ** 2)):17.3f} "
            f"{1e3 * np.max(errors[20:]):20.3f} | {np.median(times):13.2f} "
            f"{np.percentile(times, 90):8.2f} | {counts}"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    args = parser.parse_args(argv)
    nlp_table(args.quick)
    closed_loop_table(args.quick)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
