"""Robustness of the contact observer across catheters, sensors and loads.

Every preset (with friction-free channels: the reference Cosserat rod has no channel friction),
every load case (a tip contact, one contact on the body, two contacts, none) and every sensor
set (32 positions; 32 FBG gratings with the positions; 6 markers; the tip pose alone) gets a
sequence of independent frames: each pulls one tendon by a random amount and puts random
forces at random places, fixed in the loaded frame of their point and inside a friction cone
of 0.3, with magnitudes scaled by the tip's bending stiffness. One observer estimates the
frames in order, as a stream (so the streaming shortcut must notice that frames jump).

Printed per row: the statuses, how often the number of contacts is right, and over the frames
where it is: the lateral force error relative to the force (median and largest), the median
location error relative to the length, and the NEES per degree of freedom of the forces.

Usage: ``python benchmarks/robustness.py [--frames 6] [--seed 9]`` (about 3 minutes on one core).
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from models import presets  # noqa: E402
from observer import ContactObserver, ShapeMeasurement  # noqa: E402
from tests import scenarios  # noqa: E402

FRICTION = 0.3  # [-] cone of the generated forces (the observer's default)
MARKERS = np.array([5, 10, 15, 20, 26, 31])  # which of the 32 positions the 6 markers are
CASES = ("tip", "body", "two", "none")
SENSORS = ("positions", "fbg", "markers", "tip pose")


def frames_for(catheter, case, sensors, n_frames, rng):  # noqa: ANN001, ANN201
    """Independent frames of one row (see the module docstring)."""
    solver = scenarios.fine_solver(catheter)
    length = catheter.length
    stiffness = catheter.sections[-1].bending_stiffness  # [N*m^2]
    frames = []
    for i in range(n_frames):
        tensions = np.zeros(catheter.n_tendons)
        if catheter.n_tendons:
            tensions[i % catheter.n_tendons] = rng.uniform(0.2, 1.0)  # [N]
        # Up to about 1.5 EI / L^2: a large deflection, at most 0.5 N.
        magnitude = min(rng.uniform(0.3, 1.5) * stiffness / length**2, 0.5)
        places = {
            "tip": [(length, magnitude)],
            "body": [(rng.uniform(0.4, 0.8) * length, 2 * magnitude)],
            "two": [(0.5 * length, 2 * magnitude), (length, magnitude)],
            "none": [],
        }[case]
        loads = []
        for s, m in places:
            angle = rng.uniform(0.0, 2.0 * np.pi)
            direction = [np.cos(angle), np.sin(angle), FRICTION * rng.uniform(-0.8, 0.8)]
            loads.append((s, direction, m))
        try:
            contacts = scenarios.follower_forces(solver, tensions, loads) if loads else []
        except RuntimeError:
            continue  # no equilibrium for forces fixed in the loaded frame: skip the frame
        frame = scenarios.simulate(
            catheter,
            tensions,
            contacts,
            rng,
            positions=sensors != "tip pose",
            curvatures=sensors == "fbg",
            tip_pose=sensors == "tip pose",
        )
        if sensors == "markers":
            shape = frame.shape
            frame = scenarios.Frame(
                frame.tensions,
                ShapeMeasurement(
                    arc_lengths=shape.arc_lengths[MARKERS],
                    positions=shape.positions[MARKERS],
                    position_std=scenarios.POSITION_STD,
                ),
                frame.true_tensions,
                frame.contacts,
                frame.tangents,
            )
        frames.append(frame)
    return frames


def score(catheter, case, sensors, frames) -> str:  # noqa: ANN001
    """Run one observer over the frames; one table row."""
    known_tip = case == "tip" and sensors in ("markers", "tip pose")  # too little for more
    observer = ContactObserver(
        catheter,
        max_contacts=1 if known_tip else 2,
        contact_locations=[catheter.length] if known_tip else None,
    )
    statuses = collections.Counter()
    right, lateral, location, nees = 0, [], [], []
    for frame in frames:
        estimate = observer.estimate(frame.tensions, frame.shape)
        statuses[estimate.status.value] += 1
        if len(estimate.contacts) != len(frame.contacts):
            continue
        right += 1
        for (s, force), tangent in zip(frame.contacts, frame.tangents, strict=True):
            contact = min(estimate.contacts, key=lambda c: abs(c.arc_length - s))
            error = contact.force - force
            relative = np.linalg.norm(scenarios.lateral(error, tangent)) / np.linalg.norm(force)
            lateral.append(relative)
            location.append(abs(contact.arc_length - s) / catheter.length)
            try:
                nees.append(float(error @ np.linalg.solve(contact.force_covariance, error)) / 3)
            except np.linalg.LinAlgError:
                pass
    status_text = " ".join(f"{k} {v}" for k, v in sorted(statuses.items()))

    def fmt(values, how) -> str:  # noqa: ANN001
        return f"{how(values):8.3f}" if values else f"{'-':>8}"

    return (
        f"{catheter.name:<12} {case:<5} {sensors:<9} {len(frames):3d} "
        f"{100 * right / max(len(frames), 1):6.0f} {fmt(lateral, np.median)} {fmt(lateral, np.max)}"
        f" {fmt(location, np.median)} {fmt(nees, np.mean)}  {status_text}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=6)
    parser.add_argument("--seed", type=int, default=9)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    print(__doc__.splitlines()[0])
    print(
        f"{'catheter':<12} {'load':<5} {'sensors':<9} {'fr':>3} {'n ok%':>6} {'lat/|f|':>8} "
        f"{'max':>8} {'loc/L':>8} {'NEES':>8}  statuses"
    )
    for name, make in presets.PRESETS.items():
        catheter = scenarios.frictionless(make())
        for case in CASES:
            for sensors in SENSORS:
                if sensors == "tip pose" and case != "tip":
                    continue  # six numbers cannot place a contact on the body
                if sensors == "markers" and case in ("body", "two"):
                    continue
                frames = frames_for(catheter, case, sensors, args.frames, rng)
                print(score(catheter, case, sensors, frames), flush=True)


if __name__ == "__main__":
    main()
