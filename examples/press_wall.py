"""Press the tip on a wall: ramp a tendon's tension until the tip touches a rigid wall, and on.

Yaftian's catheter bends toward a rigid wall ahead of its deflected tip (tilted 30 degrees,
friction 0.2; :func:`models.scenarios.press_wall`). At each step the contact simulator finds the
quasi-static equilibrium with the wall, and one table row is printed: the tension, the tip
position, the contact force (normal and tangential) and whether the tip slides.

Headless by default, in a bounded number of steps. ``--meshcat`` starts a local Meshcat server,
prints its address and plays the ramp, then keeps the server up for ``--hold`` seconds (it never
waits for a browser). ``--html PATH`` writes the recorded ramp as one self-contained HTML file.
Both draw the wall (semi-transparent) and the contact forces as arrows.

Examples:
    python examples/press_wall.py
    python examples/press_wall.py --steps 41 --html press_wall.html
    python examples/press_wall.py --meshcat --hold 60
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from models import scenarios
from observer import MissingDependencyError


def simulate(steps: int, max_tension: float, n_links: int) -> tuple:
    """Run the ramp: the scenario, its simulator and one ``(time, state)`` per step."""
    scenario = scenarios.press_wall(steps=steps, max_tension=max_tension, n_links=n_links)
    simulator = scenario.simulator()
    return scenario, simulator, list(scenario.run(simulator))


def print_table(scenario: scenarios.Scenario, results: list) -> None:
    """One row per step: tension, tip position, normal and tangential force, slip."""
    print(f"{scenario.catheter.name}: {scenario.description} (quasi-static contact simulation)")
    header = (
        f"{'step':>4} | {'T [N]':>5} | {'tip x, y, z [mm]':>23} | {'normal [N]':>10} | "
        f"{'tangential [N]':>14} | {'slides':>6} | {'solve [ms]':>10}"
    )
    print(header)
    print("-" * len(header))
    for step, (_, state) in enumerate(results):
        tip = 1e3 * state.equilibrium.tip_position
        normal = sum(float(c.force @ c.normal) for c in state.contacts)
        tangential = sum(
            float(np.linalg.norm(c.force - (c.force @ c.normal) * c.normal)) for c in state.contacts
        )
        slides = "yes" if any(c.sliding for c in state.contacts) else ("no" if normal else "-")
        print(
            f"{step:4d} | {state.tensions[0]:5.2f} | {tip[0]:7.3f} {tip[1]:7.3f} {tip[2]:7.3f} | "
            f"{normal:10.4f} | {tangential:14.4f} | {slides:>6} | {1e3 * state.solve_time:10.1f}"
        )


def show(scenario: scenarios.Scenario, simulator, results: list, args: argparse.Namespace) -> None:  # noqa: ANN001
    """Play the ramp in the live viewer and/or record it to HTML; never waits for a browser."""
    from observer.viz import Viewer

    largest = max(float(np.linalg.norm(s.total_contact_force)) for _, s in results)
    viewer = Viewer(
        simulator.chain,
        server=args.meshcat,
        open=args.meshcat and args.open,
        force_scale=0.4 * scenario.catheter.length / max(largest, 1e-9),
    )
    try:
        viewer.add_environment(scenario.environment, size=1.2 * scenario.catheter.length)
        if args.meshcat:
            print(f"\nMeshcat viewer at {viewer.url}")
        recording = viewer.recording(fps=args.fps)
        for _, state in results:
            recording.add_state(state, environment=scenario.environment)
            if args.meshcat:
                time.sleep(1.0 / args.fps)
        if args.html is not None:
            path = recording.save_html(args.html)
            print(f"recording of {recording.n_frames} frames written to {path}")
        elif args.meshcat:
            recording.play()
        if args.meshcat and args.hold > 0:
            print(f"keeping the viewer up for {args.hold:g} s (Ctrl-C to stop)")
            time.sleep(args.hold)
    finally:
        viewer.close()


def main(argv: list[str] | None = None) -> int:
    """Run the ramp; returns the process exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=16, help="tension steps (bounded)")
    parser.add_argument("--max-tension", type=float, default=1.5, help="end of the ramp [N]")
    parser.add_argument("--links", type=int, default=50, help="links of the PRB chain")
    parser.add_argument("--meshcat", action="store_true", help="show the ramp live in Meshcat")
    parser.add_argument("--open", action="store_true", help="with --meshcat, open a browser tab")
    parser.add_argument("--hold", type=float, default=30.0, help="seconds the live viewer stays")
    parser.add_argument("--fps", type=float, default=5.0, help="playback rate [frames/s]")
    parser.add_argument("--html", type=Path, help="write the recorded ramp to this HTML file")
    args = parser.parse_args(argv)
    if not 2 <= args.steps <= 200:
        parser.error(f"--steps: expected 2 to 200, got {args.steps}")
    if args.meshcat or args.html is not None:
        # Before the ramp: a missing viz extra is one line, not a traceback after the table.
        try:
            from observer.viz import Viewer  # noqa: F401
        except MissingDependencyError as error:
            print(f"{parser.prog}: error: {error}", file=sys.stderr)
            return 2

    start = time.perf_counter()
    scenario, simulator, results = simulate(args.steps, args.max_tension, args.links)
    print_table(scenario, results)
    print(f"{len(results)} steps in {time.perf_counter() - start:.2f} s")
    if args.meshcat or args.html is not None:
        show(scenario, simulator, results, args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
