"""Inspection session: sweep a tendon's tension on a preset catheter under a prescribed tip load.

At each step the large-deflection statics are solved, the shape is read by simulated sensors
(32 tracked points, 0.1 mm; 32 FBG gratings, 0.05 1/m; tensions 1 %), the contact observer
estimates the contact from that (location unknown), and one table row is printed: the tension,
the tip position, the applied tip force and the estimated one. The viewer draws both. The
simulated shape comes from the same PRB model the observer uses (the benchmarks score it on an
independent rod model). Contact with simulated tissue comes in a later issue: the tip load here
is prescribed.

Headless by default, in a bounded number of steps. ``--meshcat`` starts a local Meshcat server,
prints its address, opens a browser tab and plays the sweep, then keeps the server up for
``--hold`` seconds (it never waits for a browser). ``--html PATH`` writes the recorded session
as one self-contained HTML file that opens with no server and no network.

Examples:
    python examples/inspect_sweep.py
    python examples/inspect_sweep.py --preset back2016 --html sweep.html
    python examples/inspect_sweep.py --preset back2016 --noise-free --tip-known
    python examples/inspect_sweep.py --meshcat --hold 60
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from models import PointLoad, StaticsSolver, presets, sensors
from observer import ContactEstimate, ContactObserver, MissingDependencyError, ShapeMeasurement

#: Per preset: the tendon pulled, its largest tension [N] and the tip load [N] (base frame).
SWEEPS = {
    # Thesis range of Yaftian's motor (0-1.52 N); 0.1 N against the bend, plus a sideways part.
    "yaftian": (0, 1.5, (-0.1, 0.03, 0.0)),
    # Up to about 80 degrees of bend for Back et al.'s soft tip; a light load against the bend.
    "back2016": (0, 0.8, (-0.015, 0.005, 0.0)),
    # About 90 degrees for the ablation tip (180 degrees need about 38 N).
    "yu_ablation": (0, 20.0, (0.0, 0.05, 0.0)),
}


def estimate_contacts(
    observer: ContactObserver, eq, rng: np.random.Generator, noise: bool = True
) -> ContactEstimate:  # noqa: ANN001
    """The observer's estimate from sensor readings of ``eq`` (noisy unless ``noise=False``)."""
    length = eq.chain.catheter.length
    s = np.linspace(length / 32, length, 32)
    s_fbg = np.linspace(length / 64, length - length / 64, 32)
    scale = 1.0 if noise else 0.0
    shape = ShapeMeasurement(
        arc_lengths=s,
        positions=sensors.read_positions(eq, s, scale * 1e-4, rng),
        position_std=1e-4,
        curvature_arc_lengths=s_fbg,
        curvatures=sensors.read_curvatures(eq, s_fbg, scale * 0.05, rng),
        curvature_std=0.05,
    )
    return observer.estimate(sensors.read_tensions(eq.tensions, scale * 0.01, rng), shape)


def trusted(estimate: ContactEstimate) -> list:
    """The estimate's contacts if its status says they can be used, else none."""
    return estimate.contacts if estimate.status in ("ok", "no_contact") else []


def sweep(
    preset: str,
    n_links: int,
    steps: int,
    max_tension: float | None,
    tip_force: np.ndarray | None,
    *,
    noise: bool = True,
    tip_known: bool = False,
) -> tuple:
    """Solve the statics along the sweep: the chain and ``(tension, equilibrium, estimate)``.

    ``noise=False`` reads the sensors without noise; ``tip_known`` tells the observer that the
    contact is at the tip (``contact_locations=[L]``), where it touches with the tip's cap.
    """
    catheter = presets.PRESETS[preset]()
    tendon, default_max, default_force = SWEEPS[preset]
    top = default_max if max_tension is None else max_tension
    force = np.asarray(default_force if tip_force is None else tip_force, dtype=float)
    chain = catheter.discretize(n_links)
    solver = StaticsSolver(chain)  # warm-starts each step from the previous one
    if tip_known:
        observer = ContactObserver(
            catheter, n_links=n_links, max_contacts=1, contact_locations=[catheter.length]
        )
    else:
        observer = ContactObserver(catheter, n_links=n_links, max_contacts=2)
    rng = np.random.default_rng(0)
    load = PointLoad(catheter.length, force=force)
    results = []
    for tension in np.linspace(0.0, top, steps):
        tensions = np.zeros(catheter.n_tendons)
        tensions[tendon] = tension
        eq = solver.solve(tensions, loads=[load])
        results.append((float(tension), eq, estimate_contacts(observer, eq, rng, noise)))
    return chain, results


def print_table(preset: str, results: list) -> None:
    """One row per step: tension, tip position, applied and estimated tip force, status."""
    print(f"{preset}: tension sweep under a prescribed tip load (PRB statics)")
    header = (
        f"{'step':>4} | {'T [N]':>6} | {'tip x, y, z [mm]':>23} | {'applied [N]':>11} | "
        f"{'estimated [N]':>13} | {'status':>11} | {'solve [ms]':>10}"
    )
    print(header)
    print("-" * len(header))
    for step, (tension, eq, estimate) in enumerate(results):
        estimates = trusted(estimate)
        tip = 1e3 * eq.tip_position
        applied = np.linalg.norm(eq.loads[0].force)
        estimated = f"{np.linalg.norm(estimates[0].force):13.3f}" if estimates else f"{'n/a':>13}"
        print(
            f"{step:4d} | {tension:6.2f} | {tip[0]:7.2f} {tip[1]:7.2f} {tip[2]:7.2f} | "
            f"{applied:11.3f} | {estimated} | {estimate.status.value:>11} | "
            f"{1e3 * eq.solve_time:10.1f}"
        )


def _arrow_scale(length: float, force: float) -> float:
    """Arrow length per newton [m/N]: the largest force 20 to 40 % of the catheter long.

    That is 0.4 L per largest force, rounded down to 1, 2 or 5 times a power of ten so that
    the legend reads well.
    """
    raw = 0.4 * length / max(force, 1e-9)
    decade = 10.0 ** np.floor(np.log10(raw))
    return next(m * decade for m in (5.0, 2.0, 1.0) if m * decade <= raw)


def show(chain, results: list, args: argparse.Namespace) -> None:
    """Play the sweep in the live viewer and/or record it to HTML; never waits for a browser."""
    from observer.viz import Viewer

    largest = max(np.linalg.norm(eq.loads[0].force) for _, eq, _ in results)
    viewer = Viewer(
        chain,
        server=args.meshcat,
        open=args.meshcat and args.open,
        force_scale=_arrow_scale(chain.catheter.length, largest),
    )
    try:
        if args.meshcat:
            print(f"\nMeshcat viewer at {viewer.url}")
        recording = viewer.recording(fps=args.fps)
        for _, eq, estimate in results:
            recording.add(eq, estimated_contacts=trusted(estimate))
            if args.meshcat:
                time.sleep(1.0 / args.fps)
        if args.html is not None:
            path = recording.save_html(args.html, autoplay=not args.no_autoplay)
            print(f"recording of {recording.n_frames} frames written to {path}")
        elif args.meshcat:
            recording.play()
        if args.meshcat and args.hold > 0:
            print(f"keeping the viewer up for {args.hold:g} s (Ctrl-C to stop)")
            time.sleep(args.hold)
    finally:
        viewer.close()


def main(argv: list[str] | None = None) -> int:
    """Run the session; returns the process exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=sorted(SWEEPS), default="yaftian")
    parser.add_argument("--links", type=int, default=50, help="links of the PRB chain")
    parser.add_argument("--steps", type=int, default=11, help="tension steps (bounded)")
    parser.add_argument("--max-tension", type=float, help="largest tension [N] (preset default)")
    parser.add_argument(
        "--tip-load", type=float, nargs=3, metavar=("FX", "FY", "FZ"), help="tip force [N]"
    )
    parser.add_argument("--noise-free", action="store_true", help="read the sensors without noise")
    parser.add_argument(
        "--tip-known", action="store_true", help="tell the observer the contact is at the tip"
    )
    parser.add_argument("--meshcat", action="store_true", help="show the sweep live in Meshcat")
    parser.add_argument("--open", action="store_true", help="with --meshcat, open a browser tab")
    parser.add_argument("--hold", type=float, default=30.0, help="seconds the live viewer stays")
    parser.add_argument("--fps", type=float, default=5.0, help="playback rate [frames/s]")
    parser.add_argument("--html", type=Path, help="write the recorded session to this HTML file")
    parser.add_argument(
        "--no-autoplay", action="store_true", help="the HTML opens on the last frame, paused"
    )
    args = parser.parse_args(argv)
    if not 2 <= args.steps <= 1000:
        parser.error(f"--steps: expected 2 to 1000, got {args.steps}")
    if args.meshcat or args.html is not None:
        # Before the sweep: a missing viz extra is one line, not a traceback after the table.
        try:
            from observer.viz import Viewer  # noqa: F401
        except MissingDependencyError as error:
            print(f"{parser.prog}: error: {error}", file=sys.stderr)
            return 2

    start = time.perf_counter()
    chain, results = sweep(
        args.preset,
        args.links,
        args.steps,
        args.max_tension,
        args.tip_load,
        noise=not args.noise_free,
        tip_known=args.tip_known,
    )
    print_table(args.preset, results)
    print(f"{len(results)} steps in {time.perf_counter() - start:.2f} s")
    if args.meshcat or args.html is not None:
        show(chain, results, args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
