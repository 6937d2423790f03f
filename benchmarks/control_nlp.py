"""The NLP variant of the steering MPC next to the QP one: speed and prediction accuracy.

For moves of growing size from a deflected catheter (free space, one step of each
controller after a reset, then repeated steps with the same measurement for the timing),
the table prints the CPU time of a controller step (``time.thread_time``, median; the
machine may be loaded), the largest error over the horizon of the predicted tip against
the statics of a 4x finer chain at the predicted inputs, and the difference of the two
first commands. The NLP's first call also builds its problem (printed apart). Run on one
core::

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/control_nlp.py

``--quick`` runs fewer repetitions and one chain (a smoke test, not the figures).
:func:`nlp_table` is the function another benchmark may call to add these rows.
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

from models import StaticsSolver, presets  # noqa: E402
from observer import ShapeMeasurement, SteeringMPC, TipTarget  # noqa: E402
from observer.control.loop import controller_catheter  # noqa: E402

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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    args = parser.parse_args(argv)
    nlp_table(args.quick)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
