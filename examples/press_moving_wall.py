"""Press the tip on a beating wall with 0.2 N: force regulation from the observer's estimate.

Yaftian's catheter, bent by a tendon, rests its tip on a wall that moves 5 mm at 1 Hz along
its normal (the atrial wall with the heartbeat). The steering MPC advances and retracts the
catheter (insertion) and adjusts the tendons to hold 0.2 N on the wall, never more than the
0.4 N limit, with no force sensor: the force it feeds back is the contact observer's
estimate from simulated shape sensing (positions, FBG curvatures) and tensions. The plant
differs from the controller's model (4x the links, stiffness +20 % calibrated on simulated
bench trials, tendon friction unknown, noise, one step of delay). A table prints the true
and estimated force along the wall normal, the insertion and the status.

Headless by default, in bounded time (``--seconds``). ``--meshcat`` plays the run live (the
catheter, the moving wall, true and estimated contact forces); ``--html PATH`` records it.

Examples:
    python examples/press_moving_wall.py
    python examples/press_moving_wall.py --seconds 3 --wall-stiffness 300 --assumed 600
    python examples/press_moving_wall.py --gap 1e-3 --amplitude 0   # free space to contact
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from observer.control import setups
from observer.control.show import add_view_arguments, show_requested, views_unavailable


def main(argv: list[str] | None = None) -> int:
    """Run the loop; returns the process exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="duration [s]")
    parser.add_argument("--force", type=float, default=0.2, help="force target [N]")
    parser.add_argument("--amplitude", type=float, default=5e-3, help="wall motion [m]")
    parser.add_argument("--wall-stiffness", type=float, help="compliant wall [N/m]")
    parser.add_argument("--assumed", type=float, help="stiffness the controller assumes [N/m]")
    parser.add_argument("--gap", type=float, default=0.0, help="start this far from the wall [m]")
    add_view_arguments(parser)
    args = parser.parse_args(argv)
    if not 0.1 <= args.seconds <= 30.0:
        parser.error(f"--seconds: expected 0.1 to 30, got {args.seconds}")
    if (error := views_unavailable(args)) is not None:
        print(f"{parser.prog}: error: {error}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    setup = setups.force_regulation(
        duration=args.seconds,
        force=args.force,
        amplitude=args.amplitude,
        wall_stiffness=args.wall_stiffness,
        assumed_stiffness=args.assumed,
        approach_gap=args.gap,
    )
    result = setup.run(keep_states=args.meshcat or args.html is not None)
    normal = setup.normal
    true = result.true_forces @ normal
    estimated = result.estimated_forces @ normal
    print(f"{setup.description} (limit 0.4 N); force along the wall normal")
    header = (
        f"{'t [s]':>5} | {'true [N]':>8} {'estimated [N]':>13} | {'insertion [mm]':>14} | "
        f"{'T1 [N]':>6} | status"
    )
    print(header)
    print("-" * len(header))
    for k in range(0, len(result.times), 5):
        print(
            f"{result.times[k]:5.2f} | {true[k]:8.4f} {estimated[k]:13.4f} | "
            f"{1e3 * result.insertions[k]:14.3f} | {result.commands[k, 0]:6.3f} | "
            f"{result.statuses[k].value}"
        )
    counted = result.times >= setup.settle_time
    error = true[counted] - args.force
    print(
        f"force RMSE {np.sqrt(np.mean(error**2)):.4f} N after {setup.settle_time:g} s, "
        f"largest {true.max():.3f} N, on the body {result.max_contact_forces.max():.3f} N; "
        f"step {1e3 * np.median(result.step_times):.2f} ms; "
        f"total {time.perf_counter() - start:.1f} s"
    )
    show_requested(setup, result, args, every=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
