"""Main demo: what the library does today, as a compact table.

Builds Yaftian's catheter (``models.presets.yaftian``), sweeps the tendon tension from 0 to
1.5 N in free space and with a 0.2 N tip load, and prints the tip positions. For the loaded
shapes, simulated sensors read 32 positions (0.1 mm), 32 FBG curvatures (0.05 1/m) and the
tensions (1 %), and the contact observer estimates where the contact is and its force,
location unknown. Then the contact simulation presses the tip on a rigid wall by a tension
ramp (``models.ContactSimulator``: the wall's force is found, not given), simulated sensors read
the simulated shape, and the observer estimates the wall's force from them, against the
simulated truth. Finally the steering MPC holds 0.2 N on a wall that moves 5 mm at 1 Hz, fed
back by the observer's estimate only (no force sensor), against a plant that differs from its
model. Writes the chain's URDF. ``--meshcat`` opens the live viewer (needs the
``viz`` extra).

Run ``catheter-demo --help`` for the options.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from models import ContactSimulator, Environment, Plane, PointLoad, StaticsSolver, presets, sensors

from .contact_observer import ContactObserver
from .exceptions import MissingDependencyError
from .measurement import ShapeMeasurement

__all__ = ["force_regulation_run", "main", "statics_sweep", "wall_sweep"]


def statics_sweep(
    n_links: int = 50, tensions: np.ndarray | None = None, tip_load: float = 0.2
) -> list[dict[str, float]]:
    """Tip positions of Yaftian's catheter over a tension sweep, free and with a tip load.

    Args:
        n_links: Links of the PRB chain.
        tensions: Tensions of tendon 1 [N] (default 0 to 1.5 N in 0.25 N steps).
        tip_load: Magnitude of the tip force, pushing toward -x (against the bend) [N].

    Returns:
        One row per tension with tip positions [mm] and solve times [ms].
    """
    catheter = presets.yaftian()
    chain = catheter.discretize(n_links)
    if tensions is None:
        tensions = np.linspace(0.0, 1.5, 7)
    free, loaded = StaticsSolver(chain), StaticsSolver(chain)
    load = PointLoad(catheter.length, force=np.array([-tip_load, 0.0, 0.0]))
    observer = ContactObserver(catheter, n_links=n_links, max_contacts=2)
    rng = np.random.default_rng(0)
    s = np.linspace(catheter.length / 32, catheter.length, 32)
    s_fbg = np.linspace(catheter.length / 64, catheter.length * (1 - 1 / 64), 32)
    rows = []
    for tension in tensions:
        eq_free = free.solve([tension, 0.0])
        eq_load = loaded.solve([tension, 0.0], loads=[load])
        shape = ShapeMeasurement(
            arc_lengths=s,
            positions=sensors.read_positions(eq_load, s, 1e-4, rng),
            curvature_arc_lengths=s_fbg,
            curvatures=sensors.read_curvatures(eq_load, s_fbg, 0.05, rng),
        )
        estimate = observer.estimate(sensors.read_tensions(eq_load.tensions, 0.01, rng), shape)
        tangent = eq_load.tangents([catheter.length])[0]
        contact = estimate.contacts[-1] if estimate.contacts else None
        lateral = (
            np.nan
            if contact is None
            else np.linalg.norm(contact.force - (contact.force @ tangent) * tangent)
        )
        rows.append(
            {
                "tension": float(tension),
                "free_x": 1e3 * eq_free.tip_position[0],
                "free_z": 1e3 * eq_free.tip_position[2],
                "load_x": 1e3 * eq_load.tip_position[0],
                "load_z": 1e3 * eq_load.tip_position[2],
                "free_ms": 1e3 * eq_free.solve_time,
                "load_ms": 1e3 * eq_load.solve_time,
                "iterations": eq_load.iterations,
                "status": estimate.status.value,
                "contacts": len(estimate.contacts),
                "estimated_s": np.nan if contact is None else 1e3 * contact.arc_length,
                "estimated_lateral": lateral,
                "estimate_ms": 1e3 * estimate.solve_time,
            }
        )
    return rows


def wall_sweep(n_links: int = 50, wall_distance: float = 3e-3) -> list[dict[str, float]]:
    """The tip pressed on a rigid wall by a tension ramp, simulated, then estimated.

    Args:
        n_links: Links of the simulator's and the observer's chains.
        wall_distance: Lateral distance of the wall from the straight catheter's surface [m].

    Returns:
        One row per tension: the simulated contact force and tip, and the observer's estimate
        of the wall's force from simulated positions, FBG and tensions [N], [mm], [ms].
    """
    catheter = presets.yaftian()
    radius = 0.5 * catheter.outer_diameter
    wall = Plane(point=[wall_distance + radius, 0.0, 0.0], normal=[-1.0, 0.0, 0.0])
    simulator = ContactSimulator(catheter, Environment([wall]), n_links=n_links)
    observer = ContactObserver(catheter, n_links=n_links, max_contacts=2)
    rng = np.random.default_rng(1)
    s = np.linspace(catheter.length / 32, catheter.length, 32)
    s_fbg = np.linspace(catheter.length / 64, catheter.length * (1 - 1 / 64), 32)
    rows = []
    for tension in np.linspace(0.0, 3.0, 13):
        state = simulator.solve([tension, 0.0])
        readings = sensors.read_state(state, s, s_fbg, rng=rng)
        shape = ShapeMeasurement(
            arc_lengths=readings.arc_lengths,
            positions=readings.positions,
            position_std=readings.position_std,
            curvature_arc_lengths=readings.curvature_arc_lengths,
            curvatures=readings.curvatures,
            curvature_std=readings.curvature_std,
        )
        estimate = observer.estimate(readings.tensions, shape)
        truth = state.total_contact_force
        found = np.sum([c.force for c in estimate.contacts], axis=0) if estimate.contacts else 0
        rows.append(
            {
                "tension": float(tension),
                "tip_x": 1e3 * state.equilibrium.tip_position[0],
                "true_x": float(truth[0]),
                "estimated_x": float(np.asarray(found + np.zeros(3))[0]),
                "status": estimate.status.value,
                "contacts": len(estimate.contacts),
                "simulate_ms": 1e3 * state.solve_time,
                "estimate_ms": 1e3 * estimate.solve_time,
            }
        )
    return rows


def force_regulation_run(n_links: int = 50, duration: float = 1.0) -> list[dict[str, object]]:
    """The steering MPC holding 0.2 N on the moving wall (:mod:`observer.control.setups`).

    Args:
        n_links: Links of the controller's and the observer's chains (the plant has 4x).
        duration: Simulated time [s].

    Returns:
        One row per 0.1 s: the true and estimated force along the wall normal [N], the
        insertion [mm], the status and the controller's step time [ms].
    """
    from .control import setups

    setup = setups.force_regulation(duration=duration, n_links=n_links)
    result = setup.run()
    normal = setup.normal
    true, estimated = result.true_forces @ normal, result.estimated_forces @ normal
    return [
        {
            "time": float(result.times[k]),
            "true": float(true[k]),
            "estimated": float(estimated[k]),
            "insertion": 1e3 * float(result.insertions[k]),
            "status": result.statuses[k].value,
            "step_ms": 1e3 * float(result.step_times[k]),
        }
        for k in range(0, len(result.times), 10)
    ]


def _print_force_table(rows: list[dict[str, object]]) -> None:
    print("\nSteering MPC: hold 0.2 N on a wall moving 5 mm at 1 Hz (limit 0.4 N), force from")
    print("the observer's estimate only; the plant has 4x links, +20 % stiffness, tendon friction")
    header = (
        f"{'t [s]':>5} | {'true [N]':>8} {'est. [N]':>8} | {'insertion [mm]':>14} | "
        f"{'status':>11} | {'step [ms]':>9}"
    )
    print(header)
    print("-" * len(header))
    for row in rows:
        print(
            f"{row['time']:5.2f} | {row['true']:8.4f} {row['estimated']:8.4f} | "
            f"{row['insertion']:14.3f} | {row['status']:>11} | {row['step_ms']:9.2f}"
        )


def _print_wall_table(rows: list[dict[str, float]]) -> None:
    print("\nContact simulation: the tip pressed on a rigid wall 3 mm away by the tension ramp;")
    print("the observer estimates the wall's force from simulated positions + FBG + tensions")
    header = (
        f"{'T [N]':>6} | {'tip x [mm]':>10} | {'true f_x [N]':>12} {'est. f_x [N]':>12} "
        f"{'status':>10} | {'simulate, est. [ms]':>19}"
    )
    print(header)
    print("-" * len(header))
    for row in rows:
        print(
            f"{row['tension']:6.2f} | {row['tip_x']:10.3f} | {row['true_x']:12.4f} "
            f"{row['estimated_x']:12.4f} {row['status']:>10} | "
            f"{row['simulate_ms']:8.1f} {row['estimate_ms']:10.1f}"
        )


def _print_table(rows: list[dict[str, float]], tip_load: float) -> None:
    print("Yaftian catheter (L = 40 mm, EI = 723.7 N*mm^2), tendon 1 pulled")
    print(
        f"statics: free, and with a {tip_load:g} N tip load toward -x; estimate: contact observer"
    )
    print("on noisy positions + FBG of the loaded shape, location unknown (true: one contact")
    print(f"at s = 40 mm, {tip_load:g} N toward -x; lateral = perpendicular to the tip tangent)")
    header = (
        f"{'T [N]':>6} | {'free tip x,z [mm]':>17} | {'loaded tip x,z [mm]':>19} | "
        f"{'est. s [mm]':>11} {'lateral [N]':>11} {'status':>10} | {'solve, est. [ms]':>16}"
    )
    print(header)
    print("-" * len(header))
    for row in rows:
        print(
            f"{row['tension']:6.2f} | {row['free_x']:8.3f} {row['free_z']:8.3f} | "
            f"{row['load_x']:9.3f} {row['load_z']:9.3f} | {row['estimated_s']:11.2f} "
            f"{row['estimated_lateral']:11.4f} {row['status']:>10} | "
            f"{row['load_ms']:7.2f} {row['estimate_ms']:8.1f}"
        )


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    """Run the demo; returns the process exit code (``prog``: the name usage messages show)."""
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--links", type=int, default=50, help="links of the PRB chain")
    parser.add_argument("--tip-load", type=float, default=0.2, help="tip force [N]")
    parser.add_argument(
        "--output-dir", type=Path, default=Path("demo_output"), help="where the URDF is written"
    )
    parser.add_argument("--meshcat", action="store_true", help="show the sweep in Meshcat")
    args = parser.parse_args(argv)
    if args.meshcat:
        try:  # before the sweep: a missing extra is said at once, without a traceback
            from .viz import Viewer  # noqa: F401
        except MissingDependencyError as error:
            print(f"catheter-demo: {error}", file=sys.stderr)
            return 2

    start = time.perf_counter()
    rows = statics_sweep(args.links, tip_load=args.tip_load)
    _print_table(rows, args.tip_load)
    _print_wall_table(wall_sweep(args.links))
    _print_force_table(force_regulation_run(args.links))
    args.output_dir.mkdir(parents=True, exist_ok=True)
    urdf = presets.yaftian().discretize(args.links).to_urdf(args.output_dir / "yaftian.urdf")
    print(f"\nURDF written to {urdf}; total {time.perf_counter() - start:.2f} s")
    if args.meshcat:
        _show_in_meshcat(args.links, args.tip_load)
    return 0


def _show_in_meshcat(n_links: int, tip_load: float) -> None:
    from .viz import Viewer

    catheter = presets.yaftian()
    chain = catheter.discretize(n_links)
    viewer = Viewer(chain, open=True)
    solver = StaticsSolver(chain)
    load = PointLoad(catheter.length, force=np.array([-tip_load, 0.0, 0.0]))
    for tension in np.linspace(0.0, 1.5, 61):
        viewer.show(solver.solve([tension, 0.0], loads=[load]))
        time.sleep(1 / 30)
    print(f"Meshcat at {viewer.url}")


if __name__ == "__main__":
    raise SystemExit(main())
