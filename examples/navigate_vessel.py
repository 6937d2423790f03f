"""Steer the tip through a curved vessel: insertion, tendons and body contacts, in closed loop.

Back et al.'s catheter is pushed out of an introducer into an aortic-arch-like vessel
(``models.scenarios.vessel_insertion``: a 12 mm bend, a lumen 2.5 mm wider than the
catheter, wall friction 0.1). The tip's target moves along the vessel's centreline at
5 mm/s; the steering MPC inserts and pulls the tendons so that the tip follows it, while the
body rests on the wall in the bend. The contact observer estimates every contact from
simulated shape sensing and tensions (the insertion given); the controller filters them
across frames (``ContactSmoothing``) and each filtered one enters its prediction as a load
that holds its wall, its force bounded by the limit. The plant differs from the
controller's model (4x the links, stiffness +20 %, tendon friction unknown, noise, one step
of delay). A table prints the tip error, the contacts (true and estimated), the insertion
and the status.

Headless by default, in bounded time (``--seconds``; the tip reaches the bend after about
1 s, so ``--seconds 5`` shows the bend). ``--meshcat`` plays the run live (the catheter, the
vessel, the reference path, true and estimated contact forces); ``--html PATH`` records it.

Examples:
    python examples/navigate_vessel.py
    python examples/navigate_vessel.py --seconds 5 --controller jacobian
    python examples/navigate_vessel.py --seconds 5 --html vessel.html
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
    parser.add_argument(
        "--controller", choices=setups.CONTROLLERS, default="mpc", help="ours or the baseline"
    )
    parser.add_argument("--speed", type=float, default=5e-3, help="target speed [m/s]")
    add_view_arguments(parser)
    args = parser.parse_args(argv)
    if not 0.1 <= args.seconds <= 8.0:
        parser.error(f"--seconds: expected 0.1 to 8 (the vessel's end), got {args.seconds}")
    if not 0.0 < args.speed <= 10e-3:
        parser.error(f"--speed: expected a speed in (0, 0.01] m/s, got {args.speed}")
    if (error := views_unavailable(args)) is not None:
        print(f"{parser.prog}: error: {error}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    setup = setups.vessel_navigation(args.controller, duration=args.seconds, speed=args.speed)
    result = setup.run(keep_states=True)
    errors = result.tip_errors()
    print(f"{setup.description}; controller {args.controller}")
    header = (
        f"{'t [s]':>5} | {'tip error [mm]':>14} | {'contacts true/est.':>18} | "
        f"{'largest force [N]':>17} | {'insertion [mm]':>14} | status"
    )
    print(header)
    print("-" * len(header))
    for k in range(0, len(result.times), 10):
        true = len(result.states[k].contacts)
        estimated = result.estimated_counts[k]
        print(
            f"{result.times[k]:5.2f} | {1e3 * errors[k]:14.3f} | {true:>8d} / {estimated:<7d} | "
            f"{result.max_contact_forces[k]:17.3f} | {1e3 * result.insertions[k]:14.2f} | "
            f"{result.statuses[k].value}"
        )
    counted = result.times >= setup.settle_time
    if result.plant_failure is not None:
        failure = result.plant_failure
        print(f"the plant failed at {failure.time:.2f} s: {failure.message}")
    if np.any(counted):
        rmse = np.sqrt(np.mean(errors[counted] ** 2))
        print(
            f"tip RMSE {1e3 * rmse:.3f} mm after {setup.settle_time:g} s, largest "
            f"{1e3 * errors[counted].max():.3f} mm; largest contact force "
            f"{result.max_contact_forces.max():.3f} N (limit 0.4 N); "
            f"step {1e3 * np.median(result.step_times):.2f} ms; "
            f"total {time.perf_counter() - start:.1f} s"
        )
    show_requested(setup, result, args, every=2)
    return 0 if result.plant_failure is None else 1


if __name__ == "__main__":
    raise SystemExit(main())
