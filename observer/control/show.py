"""Meshcat views of a closed-loop run: live (``--meshcat``) and recorded to HTML (``--html``).

Draws the plant's catheter at every step, its walls (moving with the run), the plant's true
contact forces and the observer's estimated contacts as arrows, the reference path and the target
points, and the controller's predicted tip path over the horizon (live: every frame; HTML:
the last step's, next to the whole reference). Needs the ``viz`` extra; imported lazily.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from ..exceptions import MissingDependencyError
from .loop import LoopResult
from .setups import ClosedLoopSetup

__all__ = ["add_view_arguments", "show_requested", "show_run", "views_unavailable"]


def add_view_arguments(parser: argparse.ArgumentParser) -> None:
    """The command-line options of a closed-loop example's views (``--meshcat``, ``--html``)."""
    parser.add_argument("--meshcat", action="store_true", help="play the run live in Meshcat")
    parser.add_argument("--open", action="store_true", help="with --meshcat, open a browser")
    parser.add_argument("--hold", type=float, default=30.0, help="seconds the viewer stays up")
    parser.add_argument("--html", type=Path, help="write the recorded run to this HTML file")


def views_unavailable(args: argparse.Namespace) -> str | None:
    """Why the views the options of :func:`add_view_arguments` ask for cannot be shown.

    Checked before the run, so that a missing ``viz`` extra is one line, not a traceback
    after the table. ``None`` when no view is asked for or the extra is installed.
    """
    if not args.meshcat and args.html is None:
        return None
    try:
        from observer.viz import Viewer  # noqa: F401
    except MissingDependencyError as error:
        return str(error)
    return None


def show_requested(
    setup: ClosedLoopSetup, result: LoopResult, args: argparse.Namespace, every: int = 5
) -> Path | None:
    """:func:`show_run` as the options of :func:`add_view_arguments` ask (nothing if none)."""
    if not args.meshcat and args.html is None:
        return None
    return show_run(
        setup,
        result,
        live=args.meshcat,
        html=args.html,
        open_browser=args.open,
        hold=args.hold if args.meshcat else 0.0,
        every=every,
    )


def show_run(  # noqa: PLR0913
    setup: ClosedLoopSetup,
    result: LoopResult,
    *,
    live: bool = False,
    html: Path | None = None,
    open_browser: bool = False,
    hold: float = 0.0,
    every: int = 5,
    fps: float = 20.0,
) -> Path | None:
    """Show a run (``result`` recorded with ``keep_states=True``).

    Args:
        setup: The set-up that was run.
        result: Its record.
        live: Start a Meshcat server and play the run in it.
        html: Write the recording to this file.
        open_browser: With ``live``, open a browser tab.
        hold: Seconds the live server stays up after playing (never waits for a browser).
        every: Record one frame per this many steps.
        fps: Playback rate [frames/s].

    Returns:
        The HTML file written, or ``None``.
    """
    from ..viz import ForceArrow, Viewer

    largest = max(float(np.max(result.max_contact_forces)), 0.05)
    viewer = Viewer(
        setup.simulator.chain,
        server=live,
        open=live and open_browser,
        force_scale=0.3 * setup.simulator.catheter.length / largest,
    )
    written = None
    try:
        environment = setup.simulator.environment
        if environment.obstacles:
            viewer.add_environment(environment, size=0.8 * setup.simulator.catheter.length)
        targets = result.position_targets
        if np.all(np.isfinite(targets)):
            viewer.set_trajectory("reference", targets)
        if live:
            print(f"\nMeshcat viewer at {viewer.url}")
        recording = viewer.recording(fps=fps)
        for k in range(0, len(result.times), every):
            state = result.states[k]
            estimated = []
            if result.estimated_contacts and result.estimated_contacts[k]:
                estimated = [ForceArrow(p, f) for p, f in result.estimated_contacts[k]]
            elif np.all(np.isfinite(result.estimated_forces[k])):
                estimated = [ForceArrow(result.tips[k], result.estimated_forces[k])]
            recording.add_state(state, estimated_contacts=estimated, environment=environment)
            if live:
                viewer.show_state(state, estimated_contacts=estimated, environment=environment)
                if np.all(np.isfinite(targets[k])):
                    viewer.set_targets("target", targets[k][None, :])
                path = result.predicted_tips[k]
                if len(path) >= 2:
                    viewer.set_trajectory("predicted", path, color=(0.9, 0.5, 0.1))
                time.sleep(1.0 / fps)
        last = result.predicted_tips[-1]
        if len(last) >= 2:
            viewer.set_trajectory("predicted", last, color=(0.9, 0.5, 0.1))
        if html is not None:
            written = recording.save_html(html)
            print(f"recording of {recording.n_frames} frames written to {written}")
        if live and hold > 0:
            print(f"keeping the viewer up for {hold:g} s (Ctrl-C to stop)")
            time.sleep(hold)
    finally:
        viewer.close()
    return written
