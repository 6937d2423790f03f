"""Speed and memory of the PRB statics from 25 to 800 links: warm-started and cold solves.

Warm-started: a stream of frames whose tendon tension and tip load change a little from frame
to frame (as when steering), each solve starting from the previous equilibrium. Cold: every
solve starts from the straight rest shape with no factorization at hand. Each chain size runs
in its own process, so that its peak memory (resident set) is its own. Also timed: one
factorization of the tangent, dense (LAPACK) and structured (O(n) block LU), to show where the
solver switches (``models.tangent.DENSE_LIMIT``). Run on one core::

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/statics.py
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from models import PointLoad, StaticsSolver, presets  # noqa: E402
from models.tangent import DENSE_LIMIT  # noqa: E402

SIZES = (25, 50, 100, 200, 400, 800)


def frames(n_frames: int, length: float):
    """Tensions [N] and tip loads of a smooth steering stream."""
    for i in range(n_frames):
        phase = 2 * np.pi * i / n_frames
        tension = 0.75 + 0.5 * np.sin(phase)
        force = 0.1 + 0.05 * np.cos(phase)
        yield [tension, 0.0], [PointLoad(length, force=[-force, 0.02 * np.sin(phase), 0.0])]


def _median_time(function, repeats: int) -> float:  # noqa: ANN001
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def bench(n_links: int, n_frames: int, n_cold: int) -> dict[str, float]:
    """Time one chain size (in this process)."""
    catheter = presets.yaftian()
    chain = catheter.discretize(n_links)
    solver = StaticsSolver(chain)
    stream = list(frames(n_frames, catheter.length))
    solver.solve(*stream[0])  # warm-up: first-call overheads are not the solver's
    warm, iterations = [], []
    for tensions, loads in stream:
        start = time.perf_counter()
        eq = solver.solve(tensions, loads)
        warm.append(time.perf_counter() - start)
        iterations.append(eq.iterations)
    cold, cold_iterations = [], []
    for tensions, loads in stream[:: max(1, n_frames // n_cold)][:n_cold]:
        solver.reset()
        start = time.perf_counter()
        eq = solver.solve(tensions, loads)
        cold.append(time.perf_counter() - start)
        cold_iterations.append(eq.iterations)
    tangent = solver.evaluate(eq.q, solver.problem(*stream[-1])).tangent
    assert tangent is not None
    repeats = max(3, 2000 // n_links)
    structured = _median_time(lambda: tangent.factor(structured=True), repeats)
    dense = _median_time(lambda: tangent.factor(structured=False), max(3, repeats // 4))
    return {
        "nv": chain.nv,
        "warm_ms": 1e3 * float(np.median(warm)),
        "warm_p99_ms": 1e3 * float(np.percentile(warm, 99)),
        "warm_iterations": float(np.mean(iterations)),
        "cold_ms": 1e3 * float(np.median(cold)),
        "cold_iterations": float(np.mean(cold_iterations)),
        "factor_structured_ms": 1e3 * structured,
        "factor_dense_ms": 1e3 * dense,
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="warm frames at 50 links")
    parser.add_argument("--cold", type=int, default=20)
    parser.add_argument("--single", type=int, help=argparse.SUPPRESS)  # one size, JSON out
    args = parser.parse_args()
    if args.single:
        frames_here = max(20, args.frames * 50 // max(args.single, 50))
        print(json.dumps(bench(args.single, frames_here, max(3, args.cold * 50 // args.single))))
        return
    print("PRB statics, Yaftian catheter, tendon + tip load stream (medians, 1 core)")
    print(f"(the solver factorizes densely up to {DENSE_LIMIT} coordinates, in O(n) beyond)")
    header = (
        f"{'links':>5} {'DoF':>5} | {'warm [ms]':>9} {'p99 [ms]':>9} {'iter':>5} |"
        f" {'cold [ms]':>9} {'iter':>5} | {'LU dense':>9} {'LU O(n)':>8} | {'peak [MB]':>9}"
    )
    print(header)
    print("-" * len(header))
    for n in SIZES:
        command = [sys.executable, __file__, "--single", str(n), "--frames", str(args.frames)]
        command += ["--cold", str(args.cold)]
        r = json.loads(subprocess.run(command, check=True, capture_output=True, text=True).stdout)
        print(
            f"{n:5d} {r['nv']:5d} | {r['warm_ms']:9.3f} {r['warm_p99_ms']:9.3f} "
            f"{r['warm_iterations']:5.1f} | {r['cold_ms']:9.3f} {r['cold_iterations']:5.1f} | "
            f"{r['factor_dense_ms']:9.3f} {r['factor_structured_ms']:8.3f} | {r['peak_mb']:9.0f}"
        )


if __name__ == "__main__":
    main()
