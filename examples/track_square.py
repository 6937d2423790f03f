"""Track a 10 mm square with the tip in free space: the steering MPC in closed loop.

Back et al.'s four-tendon catheter traces a 10 mm square in the plane 3 mm below its straight
tip, one lap in 10 s at 100 Hz, by tensions and insertion. The plant is a contact simulator
that differs from the controller's model (4x the links, stiffness +20 %, tendon friction the
controller does not know, 1 % tension noise, 0.1 mm sensor noise, one step of delay); the
controller sees only the simulated sensors. A table prints the tip error per second, the
constraint checks and the step times, next to the resolved-rate (Jacobian) baseline.

Headless by default, in bounded time (``--seconds``). ``--meshcat`` plays the run live (the
catheter, the square, the target, the predicted tip path); ``--html PATH`` records it.

Examples:
    python examples/track_square.py
    python examples/track_square.py --seconds 10 --shape circle
    python examples/track_square.py --html square.html
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from observer.control import setups
from observer.control.show import add_view_arguments, show_requested, views_unavailable


def summary(name: str, result) -> str:  # noqa: ANN001
    """RMSE and max tip error after the first second, and the step time."""
    errors = result.tip_errors()[result.times >= 1.0]
    return (
        f"{name:>10} | RMSE {1e3 * np.sqrt(np.mean(errors**2)):6.3f} mm | "
        f"max {1e3 * errors.max():6.3f} mm | step {1e3 * np.median(result.step_times):5.2f} ms"
    )


def main(argv: list[str] | None = None) -> int:
    """Run the loop; returns the process exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="duration (10: one lap)")
    parser.add_argument("--shape", choices=("square", "circle"), default="square")
    parser.add_argument("--no-baseline", action="store_true", help="skip the Jacobian baseline")
    add_view_arguments(parser)
    args = parser.parse_args(argv)
    if not 1.0 < args.seconds <= 60.0:
        parser.error(f"--seconds: expected more than 1 and up to 60, got {args.seconds}")
    if (error := views_unavailable(args)) is not None:
        print(f"{parser.prog}: error: {error}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    setup = setups.tip_tracking(args.shape, duration=args.seconds)
    result = setup.run(keep_states=args.meshcat or args.html is not None)
    print(f"{setup.description}; plant differs from the model (see the docstring)")
    header = f"{'t [s]':>5} | {'tip error mean, max [mm]':>24} | {'tensions [N]':>27} | status"
    print(header)
    print("-" * len(header))
    errors = result.tip_errors()
    for second in range(int(np.ceil(args.seconds))):
        window = (result.times >= second) & (result.times < second + 1)
        if not np.any(window):
            continue
        k = np.flatnonzero(window)[-1]
        tensions = " ".join(f"{t:6.3f}" for t in result.commands[k, :4])
        mean, largest = 1e3 * errors[window].mean(), 1e3 * errors[window].max()
        print(
            f"{second + 1:5d} | {mean:11.3f} {largest:12.3f} | "
            f"{tensions:>27} | {result.statuses[k].value}"
        )
    print(summary("MPC", result))
    if not args.no_baseline:
        baseline = setups.tip_tracking(args.shape, "jacobian", duration=args.seconds).run()
        print(summary("Jacobian", baseline))
    print(f"total {time.perf_counter() - start:.1f} s")
    show_requested(setup, result, args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
