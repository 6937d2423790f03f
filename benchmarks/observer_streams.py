"""Time per frame of the contact observer on jumping streams, and its accuracy on them.

Streams (made here, from the public API): contacts appear and vanish, their forces and the
tendon tensions jump by up to 20 % of their range between frames. Data: a PRB chain with
about 2.5x the observer's links (a finer model; 128 links for the 50-link observer, 256 for
the rows of the scaling table), read by simulated sensors with realistic noise: positions
0.1 mm per coordinate at 32 points, FBG curvature 0.05 1/m at 32 gratings, tensions 1 %.

- Tip contact at the known tip place (``contact_locations=[L]``), Yaftian et al.'s
  catheter, 32 positions: the tip force (0.05-0.5 N, turning within the cone) is on for 5-40
  frames, then off for 5-40.
- Three unknown contacts on a 120 mm two-section catheter, FBG + positions: each of three
  places carries a force (30-150 mN) that comes and goes on its own schedule, so 0-3
  contacts touch at once and the set changes every few frames.

Observers: as built by default; with :meth:`ContactObserver.prepare` called first (the
streaming shortcut's check functions built before the stream, not in its first frames); and
with a frame budget of linearizations (``frame_budget``) or of wall time (``frame_time``).

Printed per stream: the distribution of the observer's time per frame (median, p90, p99,
max) as CPU time of the calling thread (``time.thread_time``: the machine may be shared; the
wall time is printed beside it), the linearizations per frame as the estimate reports them
("lin": mean and max of ``ContactEstimate.iterations``; each is an equilibrium evaluation
with its tangent factorized, its sensitivities and predictions: the floor of a frame whose
data jumped is one), the statuses,
how many frames a contact that appears takes to be reported (a contact within 5 mm, or at
the tip), and the accuracy of the frames whose status is ``ok``: force error RMS over
contacts and frames (lateral = perpendicular to the true tangent), and the share of frames
with the right number of contacts. The per-frame floor: one kinematics pass with the
measurement Jacobian, one equilibrium evaluation with its tangent factorized, and one QP of
the frame's size.

Run: ``python benchmarks/observer_streams.py [--frames N] [--links 50 100 200 400]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import qpsolvers  # noqa: E402

from models import (  # noqa: E402
    Catheter,
    Configuration,
    PointLoad,
    StaticsSolver,
    presets,
)
from observer import ContactObserver, ShapeMeasurement  # noqa: E402
from tests.scenarios import long_catheter  # noqa: E402

POSITION_STD = 1e-4  # [m] per coordinate, a tracked shape-sensing set-up
CURVATURE_STD = 0.05  # [1/m], FBG
TENSION_RELATIVE_STD = 0.01  # [-]
#: Largest jump of a tension or a force magnitude between frames, share of its range [-].
JUMP = 0.2
#: A contact counts as reported when an estimated one lies this close [m].
NEAR = 5e-3


@dataclass
class StreamFrame:
    """One frame of a stream: what the sensors read and what was true."""

    tensions: np.ndarray  # measured [N]
    shape: ShapeMeasurement
    contacts: list[tuple[float, np.ndarray]]  # true (arc length [m], force [N])
    tangents: list[np.ndarray]  # true backbone tangent at each contact


def _jump(value: float, low: float, high: float, rng: np.random.Generator) -> float:
    """A step of up to JUMP of the range, reflected into [low, high]."""
    value += rng.uniform(-JUMP, JUMP) * (high - low)
    if value < low:
        value = 2 * low - value
    if value > high:
        value = 2 * high - value
    return float(np.clip(value, low, high))


def _schedule(n_frames: int, rng: np.random.Generator, on: tuple, off: tuple) -> np.ndarray:
    """On/off of a contact per frame: runs of ``on`` and ``off`` frames (ranges), off first."""
    state, out = False, np.zeros(n_frames, dtype=bool)
    i = int(rng.integers(*off))
    while i < n_frames:
        state = not state
        run = int(rng.integers(*(on if state else off)))
        out[i : i + run] = state
        i += run
    return out


def _read(
    solver: StaticsSolver,
    catheter: Catheter,
    tensions: np.ndarray,
    contacts: list[tuple[float, np.ndarray]],
    rng: np.random.Generator,
    curvatures: bool,
) -> StreamFrame:
    """Solve the fine chain and read it through the sensors, with noise."""
    length = catheter.length
    eq = solver.solve(tensions, [PointLoad(s, f) for s, f in contacts])
    s_pos = np.linspace(length / 32, length, 32)
    kwargs: dict = dict(
        arc_lengths=s_pos,
        positions=eq.positions(s_pos) + rng.normal(scale=POSITION_STD, size=(32, 3)),
        position_std=POSITION_STD,
    )
    if curvatures:
        s_fbg = np.linspace(length / 64, length - length / 64, 32)
        u = eq.curvatures(s_fbg)[:, :2] + rng.normal(scale=CURVATURE_STD, size=(32, 2))
        kwargs.update(curvature_arc_lengths=s_fbg, curvatures=u, curvature_std=CURVATURE_STD)
    noise = 1 + rng.normal(scale=TENSION_RELATIVE_STD, size=len(tensions))
    measured = np.maximum(np.asarray(tensions) * noise, 0.0)
    tangents = [eq.tangents([s])[0] for s, _ in contacts]
    return StreamFrame(measured, ShapeMeasurement(**kwargs), list(contacts), tangents)


def tip_stream(n_frames: int, rng: np.random.Generator, fine_links: int = 128) -> list:
    """Tip contact on Yaftian's catheter that comes and goes; tension and force jump."""
    catheter = presets.yaftian()
    solver = StaticsSolver(catheter.discretize(fine_links))
    touching = _schedule(n_frames, rng, on=(5, 40), off=(5, 40))
    tension, magnitude, angle = 0.6, 0.2, 0.0
    frames = []
    for i in range(n_frames):
        tension = _jump(tension, 0.0, 1.2, rng)  # [N]
        magnitude = _jump(magnitude, 0.05, 0.5, rng)  # [N]
        angle = _jump(angle, -0.5, 0.5, rng)  # [rad], direction in the x-y plane
        contacts = []
        if touching[i]:
            # Against the bend (the tendon pulls toward +x), a slight push back along the axis.
            direction = np.array([-np.cos(angle), np.sin(angle), -0.1])
            contacts = [(catheter.length, magnitude * direction / np.linalg.norm(direction))]
        frames.append(_read(solver, catheter, np.array([tension, 0.0]), contacts, rng, False))
    return frames


#: The three places of the multi-contact stream and their force directions in the base frame.
PLACES = (
    (0.048, np.array([0.0, -1.0, 0.0])),
    (0.086, np.array([0.85, 0.53, 0.0])),
    (0.12, np.array([-0.99, 0.0, -0.16])),
)


def multi_stream(n_frames: int, rng: np.random.Generator, fine_links: int = 128) -> list:
    """Up to three unknown contacts coming and going on the 120 mm catheter; FBG + positions."""
    catheter = long_catheter()
    solver = StaticsSolver(catheter.discretize(fine_links))
    schedules = [_schedule(n_frames, rng, on=(8, 40), off=(5, 30)) for _ in PLACES]
    tension = 0.5
    magnitudes = [0.09, 0.09, 0.09]
    frames = []
    for i in range(n_frames):
        tension = _jump(tension, 0.2, 0.8, rng)  # [N]
        contacts = []
        for k, (s, direction) in enumerate(PLACES):
            magnitudes[k] = _jump(magnitudes[k], 0.03, 0.15, rng)  # [N]
            if schedules[k][i]:
                contacts.append((s, magnitudes[k] * direction))
        frames.append(_read(solver, catheter, np.array([tension, 0.0]), contacts, rng, True))
    return frames


def run(observer: ContactObserver, frames: list, known_tip: bool) -> dict:
    """Run the observer over a stream; times, statuses, detection delays and errors."""
    cpu, wall, statuses, reused, iterations = [], [], [], 0, []
    lateral, total, right, ok_frames = [], [], 0, 0
    delays: list[int] = []
    pending: dict[float, int] = {}  # true place -> frame it appeared
    previous: set[float] = set()
    for i, frame in enumerate(frames):
        start_cpu, start_wall = time.thread_time(), time.perf_counter()
        estimate = observer.estimate(frame.tensions, frame.shape)
        cpu.append(time.thread_time() - start_cpu)
        wall.append(time.perf_counter() - start_wall)
        statuses.append(estimate.status.value)
        iterations.append(estimate.iterations)
        reused += estimate.linearized
        places = {s for s, _ in frame.contacts}
        for s in places - previous:
            pending[s] = i
        for s in list(pending):
            if s not in places:
                pending.pop(s)  # vanished before it was reported
            elif estimate.status.value == "ok" and any(
                abs(c.arc_length - s) < NEAR for c in estimate.contacts
            ):
                delays.append(i - pending.pop(s))
        previous = places
        if estimate.status.value not in ("ok", "no_contact"):
            continue
        ok_frames += 1
        right += len(estimate.contacts) == len(frame.contacts)
        for (s, force), tangent in zip(frame.contacts, frame.tangents, strict=True):
            near = [c for c in estimate.contacts if abs(c.arc_length - s) < NEAR]
            found = near[0].force if near else np.zeros(3)
            error = found - force
            total.append(error @ error)
            lateral_error = error - (error @ tangent) * tangent
            lateral.append(lateral_error @ lateral_error)
    never = len(pending)
    return {
        "cpu": np.array(cpu),
        "wall": np.array(wall),
        "statuses": statuses,
        "delays": np.array(delays),
        "missed": never,
        "lateral": float(np.sqrt(np.mean(lateral))) if lateral else np.nan,
        "total": float(np.sqrt(np.mean(total))) if total else np.nan,
        "right": right / max(ok_frames, 1),
        "ok_share": ok_frames / len(frames),
        "reused": reused / len(frames),
        "iterations": np.array(iterations),
    }


def _print_times(name: str, result: dict, target: str, skip: int = 5) -> None:
    cpu, wall = 1e3 * result["cpu"][skip:], 1e3 * result["wall"][skip:]
    iterations = result["iterations"][skip:]
    print(
        f"  {name:<52} {np.median(cpu):7.2f} {np.percentile(cpu, 90):7.2f} "
        f"{np.percentile(cpu, 99):7.2f} {np.max(cpu):7.2f} | {np.median(wall):7.2f} "
        f"{np.max(wall):7.2f} | {np.mean(iterations):4.1f} {np.max(iterations):4d} | {target}"
    )


def _print_quality(name: str, result: dict) -> None:
    delays = result["delays"]
    counts = {s: result["statuses"].count(s) for s in sorted(set(result["statuses"]))}
    share = ", ".join(f"{s} {100 * n / len(result['statuses']):.0f}%" for s, n in counts.items())
    worst = int(np.max(delays)) if delays.size else -1
    print(
        f"  {name:<52} {1e3 * result['lateral']:7.1f} {1e3 * result['total']:7.1f} "
        f"{100 * result['right']:6.0f}% | {np.median(delays) if delays.size else np.nan:5.1f} "
        f"{worst:5d} {result['missed']:4d} | {100 * result['reused']:4.0f}% | {share}"
    )


def floor(observer: ContactObserver, frame: StreamFrame, n_contacts: int) -> dict:
    """Per-frame floor at this observer's size: kinematics + Jacobian, statics, one QP [s]."""
    chain = observer.chain
    rng = np.random.default_rng(0)
    q = rng.normal(scale=0.01, size=chain.nv)
    s = frame.shape.arc_lengths
    solver = StaticsSolver(chain)
    arc = np.linspace(0.5, 1.0, max(n_contacts, 1)) * chain.catheter.length
    problem = solver.point_force_problem(frame.tensions, arc, np.full((len(arc), 3), 0.01))
    times: dict[str, list[float]] = {"kinematics": [], "statics": [], "qp": []}
    p = 4 * n_contacts + chain.catheter.n_tendons
    m = 3 * len(s) + (64 if frame.shape.curvatures is not None else 0)
    A = rng.normal(size=(m, p))
    P, g = A.T @ A, A.T @ rng.normal(size=m)
    G, h = rng.normal(size=(2 * n_contacts + 1, p)), np.ones(2 * n_contacts + 1)
    solver_name = observer.qp.name if hasattr(observer.qp, "name") else "daqp"
    for _ in range(50):
        start = time.thread_time()
        configuration = Configuration(chain, q)
        configuration.positions(s)
        configuration.position_jacobians(s)
        times["kinematics"].append(time.thread_time() - start)
        start = time.thread_time()
        evaluation = solver.evaluate(q, problem)
        assert evaluation.tangent is not None
        evaluation.tangent.factor_checked()
        times["statics"].append(time.thread_time() - start)
        start = time.thread_time()
        qpsolvers.solve_qp(P, g, G, h, solver=solver_name)
        times["qp"].append(time.thread_time() - start)
    return {key: float(np.median(value)) for key, value in times.items()}


#: The observer set-ups compared: (label, keyword arguments, call prepare() first).
SETUPS = (
    ("defaults", {}, False),
    ("prepare()", {}, True),
    ("prepare(), frame_budget=3", {"frame_budget": 3}, True),
    ("prepare(), frame_budget=4", {"frame_budget": 4}, True),
    ("prepare(), frame_budget=6", {"frame_budget": 6}, True),
    ("prepare(), frame_time=10 ms", {"frame_time": 0.01}, True),
)


def _observer(kind: str, n_links: int, kwargs: dict) -> ContactObserver:
    if kind == "tip":
        catheter = presets.yaftian()
        return ContactObserver(
            catheter,
            n_links=n_links,
            max_contacts=1,
            contact_locations=[catheter.length],
            **kwargs,
        )
    return ContactObserver(long_catheter(), n_links=n_links, max_contacts=3, **kwargs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300, help="frames per stream")
    parser.add_argument("--links", type=int, nargs="*", default=[50, 100, 200, 400])
    args = parser.parse_args()
    rng = np.random.default_rng(12)
    streams = {"tip": tip_stream(args.frames, rng), "multi": multi_stream(args.frames, rng)}
    names = {"tip": "tip contact, known tip", "multi": "3 unknown contacts"}
    targets = {"tip": "0.5 / p99 3", "multi": "2 / p99 10 / max 20"}
    header = (
        f"  {'stream, observer':<52} {'median':>7} {'p90':>7} {'p99':>7} {'max':>7} | "
        f"{'wall med':>7} {'max':>7} | {'lin':>4} {'max':>4} | target [ms]"
    )
    print(
        f"\nTime per frame [ms], {args.frames} jumping frames per stream, 50 links, 1 core "
        "(thread CPU time; the first 5 frames left out)"
    )
    print(header)
    results = {}
    for kind in ("tip", "multi"):
        for label, kwargs, prepare in SETUPS:
            observer = _observer(kind, 50, kwargs)
            if prepare:
                observer.prepare(streams[kind][0].shape)
            result = run(observer, streams[kind], kind == "tip")
            results[kind, label] = result
            _print_times(f"{names[kind]}, {label}", result, targets[kind])
    print(
        "\nAccuracy on the same streams: frames with status ok or no_contact (a missed contact"
        " counts its whole force);\ndelay: frames from a contact's appearance until an ok"
        " estimate has it within 5 mm (target <= 5); miss: never reported;\nreuse: frames"
        " fitted on a reused linearization (the streaming shortcut)"
    )
    print(
        f"  {'stream, observer':<52} {'lat mN':>7} {'tot mN':>7} {'count':>7} | {'delay':>5} "
        f"{'worst':>5} {'miss':>4} | {'reuse':>5} | statuses"
    )
    for kind in ("tip", "multi"):
        for label, _, _ in SETUPS:
            _print_quality(f"{names[kind]}, {label}", results[kind, label])

    print(
        "\nPer-frame floor [ms] (median): kinematics + position Jacobians at the sensors, "
        "equilibrium residual + tangent factorized, one QP of the frame's size"
    )
    links = sorted({50, *args.links})
    for n_links in links:
        for kind, n_c in (("tip", 1), ("multi", 3)):
            parts = floor(_observer(kind, n_links, {}), streams[kind][0], n_c)
            print(
                f"  {names[kind] + f', {n_links} links':<34} kinematics "
                f"{1e3 * parts['kinematics']:6.3f}  statics {1e3 * parts['statics']:6.3f}  "
                f"QP {1e3 * parts['qp']:6.3f}  sum {1e3 * sum(parts.values()):6.3f}"
            )

    if args.links:
        short = max(args.frames // 3, 50)
        print(
            f"\nScale: time per frame [ms] against the observer's links ({short} frames, data:"
            " a 256-link chain; prepare() and frame_budget=6)"
        )
        print(header)
        scale = {
            "tip": tip_stream(short, np.random.default_rng(21), fine_links=256),
            "multi": multi_stream(short, np.random.default_rng(22), fine_links=256),
        }
        for kind in ("tip", "multi"):
            for n_links in args.links:
                observer = _observer(kind, n_links, {"frame_budget": 6})
                observer.prepare(scale[kind][0].shape)
                result = run(observer, scale[kind], kind == "tip")
                _print_times(f"{names[kind]}, {n_links} links", result, "")
                _print_quality(f"{'':<10}accuracy", result)


if __name__ == "__main__":
    main()
