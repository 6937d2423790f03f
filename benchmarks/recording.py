"""Rate and memory of `catheter estimate` on a long recording (1e5 frames by default).

A press_wall experiment (31 simulated frames, sensor noise) is repeated, with fresh noise, to
the requested length and written in blocks; the observer then runs over every frame, streamed
from the file and written block by block. Prints frames/s and the process's peak resident
memory before and after the estimate (bounded: it does not grow with the frame count).

    python benchmarks/recording.py            # 1e5 frames, about 6 min on one core
    python benchmarks/recording.py --frames 5000
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

# This folder has an observer.py of its own: the repository's packages come first.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import h5py  # noqa: E402
import numpy as np  # noqa: E402

from models import scenarios  # noqa: E402
from models.recording import Recording, simulate_recording  # noqa: E402
from observer.batch import EstimateOptions, estimate_file  # noqa: E402


def long_recording(path: Path, frames: int, seed: int = 0) -> Path:
    """Write a recording of ``frames`` frames: a simulated ramp repeated with fresh noise."""
    rng = np.random.default_rng(seed)
    short = simulate_recording(path.with_suffix(".short.h5"), scenarios.press_wall(), rng=rng)
    with h5py.File(short, "r") as src, h5py.File(path, "w") as out:
        out.attrs.update(dict(src.attrs))
        n = src["time"].shape[0]
        period = float(src["time"][-1]) + float(src["time"][1])
        for name in ["shape/arc_lengths", "shape/curvature_arc_lengths"]:
            out[name] = src[name][()]
        names = ["tensions", "shape/positions", "shape/curvatures", "tip/position"]
        names += ["tip/rotation"]
        for name in ["time", *names]:
            item = out.create_dataset(name, (frames, *src[name].shape[1:]), dtype="f8")
            item.attrs.update(dict(src[name].attrs))
        for first in range(0, frames, n):
            last = min(first + n, frames)
            k = last - first
            out["time"][first:last] = src["time"][:k] + period * (first // n)
            for name in names:
                values = src[name][:k]
                if name.startswith("shape/"):  # fresh noise: not the same frame again
                    values = values + rng.normal(
                        scale=0.1 * src[name].attrs["std"], size=values.shape
                    )
                out[name][first:last] = values
    short.unlink()
    return path


def peak_mb() -> float:
    scale = 1e-6 if sys.platform == "darwin" else 1e-3  # bytes on macOS, kB on Linux
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100_000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        path = long_recording(Path(folder) / "long.h5", args.frames)
        with Recording(path) as rec:
            start = time.perf_counter()
            count = sum(1 for _ in rec.iter_frames())
            read_rate = count / (time.perf_counter() - start)
        before = peak_mb()
        start = time.perf_counter()
        summary = estimate_file(path, Path(folder) / "out.h5", EstimateOptions())
        elapsed = time.perf_counter() - start
        after = peak_mb()
    print(
        f"{'frames':>8} | {'read [frames/s]':>15} | {'estimate [frames/s]':>19} | "
        f"{'median ms/frame':>15} | {'peak RSS before, after [MB]':>27}"
    )
    print(
        f"{args.frames:>8} | {read_rate:>15.0f} | {args.frames / elapsed:>19.1f} | "
        f"{1e3 * summary.median_solve_time:>15.2f} | {before:>13.0f} {after:>13.0f}"
    )
    print(f"statuses: {summary.statuses}")


if __name__ == "__main__":
    main()
