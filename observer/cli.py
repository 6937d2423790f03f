"""The ``catheter`` command line: simulate, estimate, plot, view recordings, write URDF.

Subcommands (each with ``--help``):

- ``catheter demo``: the main demo: statics, estimation, contact simulation (``catheter-demo``).
- ``catheter simulate SCENARIO OUT.h5``: a simulated experiment saved as a recording.
- ``catheter estimate REC.h5 [REC2.h5 ...] -o OUT``: the contact observer over every frame,
  with a progress bar; writes the recording with its ``estimate/`` group and prints a summary
  (errors against ``truth/`` when present). Several files run in parallel processes, or on a
  Dask cluster with ``--scheduler ADDRESS``.
- ``catheter plot OUT.h5 -o forces.png``: forces with 2-sigma bands, places, statuses.
- ``catheter view REC.h5 --html out.html``: the fitted shapes and forces replayed in Meshcat.
- ``catheter calibrate TRIALS.h5 -o my_catheter.yaml``: every calibration of a trials file; the
  catheter with the fitted stiffnesses (and channel friction, ``--channel-friction``) as
  YAML, the other estimates (K_m, friction, registration) in a JSON report next to it
  (``my_catheter.calibration.json``).
- ``catheter urdf PRESET_OR_YAML out.urdf``: the URDF of a preset or a catheter YAML file.

The recording format is described in ``docs/recording.md``, the trials format in
``docs/trials.md``.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from models import ModelError

from .exceptions import ObserverError

__all__ = ["main"]

_SCENARIOS = ("press_wall", "moving_wall")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="catheter", description="Contact-force estimation on tendon-driven catheters."
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    commands.add_parser(
        "demo",
        help="the main demo: statics, estimation, contact simulation (catheter-demo)",
        add_help=False,
    )

    simulate = commands.add_parser(
        "simulate", help="simulate a scenario and save it as a recording"
    )
    simulate.add_argument("scenario", choices=_SCENARIOS, help="a scenario of models.scenarios")
    simulate.add_argument("output", type=Path, help="recording to write (.h5)")
    simulate.add_argument("--steps", type=int, default=31, help="frames (press_wall) [-]")
    simulate.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")

    estimate = commands.add_parser(
        "estimate", help="estimate the contacts of every frame of recordings"
    )
    estimate.add_argument("recordings", nargs="+", type=Path, help="recording(s) (.h5)")
    estimate.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        help="output file (one recording) or folder (several, or ending in /)",
    )
    estimate.add_argument("--max-contacts", type=int, default=3, help="largest contact count")
    estimate.add_argument("--friction", type=float, default=0.3, help="wall friction [-]")
    estimate.add_argument("--links", type=int, default=50, help="links of the observer's chain")
    estimate.add_argument("--refinement", choices=("qp", "nlp"), default="qp")
    estimate.add_argument(
        "--linearization-tolerance",
        type=float,
        default=0.1,
        help="streaming shortcut [standard deviations]; 0 fits every frame in full",
    )
    estimate.add_argument("--qp-solver", default=None, help="qpsolvers backend")
    estimate.add_argument("--workers", type=int, default=None, help="local processes")
    estimate.add_argument("--scheduler", default=None, help="Dask scheduler address")
    estimate.add_argument("--no-progress", action="store_true", help="no progress bar")

    plot = commands.add_parser("plot", help="plot the estimates of a recording")
    plot.add_argument("recording", type=Path, help="an estimated recording (.h5)")
    plot.add_argument("-o", "--output", type=Path, required=True, help="image (.png, .pdf)")

    view = commands.add_parser("view", help="replay a recording in the Meshcat viewer")
    view.add_argument("recording", type=Path, help="an estimated recording (.h5)")
    view.add_argument("--html", type=Path, required=True, help="HTML file to write")
    view.add_argument("--fps", type=float, default=10.0, help="playback rate [frames/s]")

    calibrate = commands.add_parser(
        "calibrate", help="calibrate a catheter from a trials file (docs/trials.md)"
    )
    calibrate.add_argument("trials", type=Path, help="a trials file (.h5)")
    calibrate.add_argument(
        "-o", "--output", type=Path, required=True, help="calibrated catheter YAML to write"
    )
    calibrate.add_argument("--links", type=int, default=30, help="links of the fit's chain")
    calibrate.add_argument(
        "--torsion", action="store_true", help="also fit the torsional stiffness"
    )
    calibrate.add_argument(
        "--channel-friction",
        action="store_true",
        help="also fit the tendon channels' friction with the stiffness (needs tendon pulls)",
    )

    urdf = commands.add_parser("urdf", help="write the URDF of a catheter")
    urdf.add_argument("catheter", help="a preset name or a catheter YAML file")
    urdf.add_argument("output", type=Path, help="URDF file to write")
    urdf.add_argument("--links", type=int, default=50, help="links of the chain")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list[:1] == ["demo"]:
        from .demo import main as demo

        return demo(args_list[1:], prog="catheter demo")
    args = _parser().parse_args(args_list)
    try:
        return _COMMANDS[args.command](args)
    except (ModelError, ObserverError, ImportError) as error:
        print(f"catheter {args.command}: {error}", file=sys.stderr)
        return 2


def _simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from models import scenarios
    from models.recording import simulate_recording

    if args.scenario == "press_wall":
        scenario = scenarios.press_wall(steps=args.steps)
    else:
        scenario = scenarios.moving_wall(steps_per_period=max(args.steps - 1, 2))
    path = simulate_recording(args.output, scenario, rng=np.random.default_rng(args.seed))
    print(f"{scenario.name}: {len(scenario.times)} frames written to {path}")
    return 0


def _progress_bar(total: int, disable: bool) -> Any:
    try:
        from tqdm import tqdm
    except ImportError as error:
        from .exceptions import MissingDependencyError

        raise MissingDependencyError(
            'the progress bar needs tqdm: pip install "catheter-observer[data]"'
        ) from error
    return tqdm(total=total, unit="frame", disable=disable, file=sys.stderr)


def _estimate(args: argparse.Namespace) -> int:
    from models.recording import Recording

    from .batch import EstimateOptions, estimate_file, estimate_files

    options = EstimateOptions(
        max_contacts=args.max_contacts,
        friction_coefficient=args.friction,
        n_links=args.links,
        refinement=args.refinement,
        linearization_tolerance=args.linearization_tolerance,
        qp_solver=args.qp_solver,
    )
    total = 0
    for path in args.recordings:  # every file validated before any work starts
        with Recording(path) as recording:
            total += recording.n_frames
    many = len(args.recordings) > 1 or str(args.output).endswith(("/", "\\"))
    with _progress_bar(total, args.no_progress) as bar:
        if many or args.output.is_dir():
            summaries = estimate_files(
                args.recordings,
                args.output,
                options,
                workers=args.workers,
                scheduler=args.scheduler,
                progress=bar.update,
            )
        else:
            summaries = [estimate_file(args.recordings[0], args.output, options, bar.update)]
    _print_summaries(summaries)
    return 0


def _print_summaries(summaries: list[Any]) -> None:
    header = (
        f"{'recording':<28} {'frames':>7} {'ok':>6} {'no cont.':>8} {'other':>6} "
        f"{'ms/frame':>9} {'|df| RMS [N]':>13} {'ds med [mm]':>12}"
    )
    print(header)
    print("-" * len(header))
    for s in summaries:
        ok = s.statuses.get("ok", 0)
        none = s.statuses.get("no_contact", 0)
        other = s.frames - ok - none
        force = "-" if math.isnan(s.force_error) else f"{s.force_error:.4f}"
        place = "-" if math.isnan(s.place_error) else f"{1e3 * s.place_error:.2f}"
        print(
            f"{Path(s.source).name:<28} {s.frames:>7} {ok:>6} {none:>8} {other:>6} "
            f"{1e3 * s.median_solve_time:>9.2f} {force:>13} {place:>12}"
        )
    for s in summaries:
        print(f"estimates written to {s.output}")


def _plot(args: argparse.Namespace) -> int:
    from .plots import plot_estimates

    print(f"plot written to {plot_estimates(args.recording, args.output)}")
    return 0


def _view(args: argparse.Namespace) -> int:
    from types import SimpleNamespace

    from models import Configuration
    from models.recording import Recording

    from .exceptions import InputError
    from .viz import Viewer  # raises MissingDependencyError naming the viz extra

    with Recording(args.recording) as recording:
        if not recording.has_estimate:
            raise InputError(
                f"{args.recording}: no estimate/ group; run `catheter estimate` on it first"
            )
        catheter = recording.catheter
        track = recording.contact_track("estimate")
        truth = recording.contact_track("truth") if recording.has_truth else None
        q = recording.read("estimate/q")
        tensions = recording.read("estimate/tensions")
        n_links = int(recording.attributes("estimate")["n_links"])
    chain = catheter.discretize(n_links)
    viewer = Viewer(chain, server=False)
    replay = viewer.recording(fps=args.fps)

    def contacts(t: Any, k: int, covariance: bool) -> list[Any]:
        return [
            SimpleNamespace(
                position=t.positions[k, i],
                force=t.forces[k, i],
                **({"force_covariance": t.force_covariances[k, i]} if covariance else {}),
            )
            for i in range(t.count[k])
        ]

    for k in range(len(q)):
        frames = Configuration(chain, q[k]).frames
        replay.add_frame(
            frames.origins,
            frames.rotations,
            true_contacts=contacts(truth, k, False) if truth is not None else (),
            estimated_contacts=contacts(track, k, True),
            tensions=tensions[k],
        )
    print(f"replay of {len(q)} frames written to {replay.save_html(args.html)}")
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    import json

    from models.trials import calibrate, read_trials

    trials = read_trials(args.trials)
    result = calibrate(
        trials, n_links=args.links, fit_torsion=args.torsion, fit_friction=args.channel_friction
    )
    rows, report = _calibration_rows(result)
    header = f"{'parameter':<34} {'estimate':>12} {'std':>12}  unit"
    print(header)
    print("-" * len(header))
    for name, value, std, unit in rows:
        print(f"{name:<34} {value:>12.5g} {std:>12.3g}  {unit}")
    result.catheter.to_yaml(args.output)
    report_path = args.output.with_name(args.output.stem + ".calibration.json")
    report_path.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    if result.stiffness is None:
        print("no load_deflection/ trials: the catheter YAML keeps the nominal stiffnesses")
    print(f"calibrated catheter written to {args.output}, report to {report_path}")
    return 0


def _calibration_rows(result: Any) -> tuple[list[tuple[str, float, float, str]], dict[str, Any]]:
    """The table rows (name, value, std, unit) and the JSON report of a calibration."""
    from scipy.spatial.transform import Rotation

    rows: list[tuple[str, float, float, str]] = []
    report: dict[str, Any] = {"units": "SI"}
    if result.stiffness is not None:
        st = result.stiffness
        for k, (ei, std) in enumerate(
            zip(st.bending_stiffness, st.bending_stiffness_std, strict=True)
        ):
            rows.append((f"sections[{k}].bending_stiffness", ei, std, "N*m^2"))
        if st.torsional_stiffness_std is not None:
            for k, (gj, std) in enumerate(
                zip(st.torsional_stiffness, st.torsional_stiffness_std, strict=True)
            ):
                rows.append((f"sections[{k}].torsional_stiffness", gj, std, "N*m^2"))
        if st.channel_friction is not None:
            rows.append(
                (
                    "tendons[].friction_coefficient",
                    st.channel_friction,
                    st.channel_friction_std,
                    "-",
                )
            )
        report["stiffness"] = {
            "bending_stiffness": st.bending_stiffness.tolist(),
            "bending_stiffness_std": st.bending_stiffness_std.tolist(),
            "torsional_stiffness": st.torsional_stiffness.tolist(),
            "torsional_stiffness_std": None
            if st.torsional_stiffness_std is None
            else st.torsional_stiffness_std.tolist(),
            "channel_friction": st.channel_friction,
            "channel_friction_std": st.channel_friction_std,
            "residual_rms": st.residual_rms,
            "success": st.success,
        }
    if result.motor is not None:
        mo = result.motor
        rows.append(("motor_constant", mo.motor_constant, mo.motor_constant_std, "N*m/A"))
        rows.append(("motor_offset", mo.offset, mo.offset_std, "N"))
        report["motor"] = {
            "motor_constant": mo.motor_constant,
            "motor_constant_std": mo.motor_constant_std,
            "offset": mo.offset,
            "offset_std": mo.offset_std,
            "residual_std": mo.residual_std,
        }
    if result.friction is not None:
        fr = result.friction
        rows.append(
            ("friction_coefficient", fr.friction_coefficient, fr.friction_coefficient_std, "-")
        )
        report["friction"] = {
            "friction_coefficient": fr.friction_coefficient,
            "friction_coefficient_std": fr.friction_coefficient_std,
            "log_gain": fr.log_gain,
            "residual_std": fr.residual_std,
        }
    if result.registration is not None:
        rg = result.registration
        for i, axis in enumerate("xyz"):
            rows.append(
                (f"registration.translation.{axis}", rg.translation[i], rg.translation_std[i], "m")
            )
        # The rotation as a rotation vector; its std is that of a small base-frame rotation.
        rotvec = Rotation.from_matrix(rg.rotation_tracker_to_base).as_rotvec()
        for i, axis in enumerate("xyz"):
            rows.append(
                (f"registration.rotation_vector.{axis}", rotvec[i], rg.rotation_std[i], "rad")
            )
        report["registration"] = {
            "rotation_tracker_to_base": rg.rotation_tracker_to_base.tolist(),
            "translation": rg.translation.tolist(),
            "rotation_std": rg.rotation_std.tolist(),
            "translation_std": rg.translation_std.tolist(),
            "residual_rms": rg.residual_rms,
        }
    return rows, report


def _urdf(args: argparse.Namespace) -> int:
    from models import Catheter, presets

    if args.catheter in presets.PRESETS:
        catheter = presets.PRESETS[args.catheter]()
    else:
        catheter = Catheter.from_yaml(args.catheter)
    path = catheter.discretize(args.links).to_urdf(args.output)
    print(f"URDF of {catheter.name} ({args.links} links) written to {path}")
    return 0


_COMMANDS = {
    "simulate": _simulate,
    "estimate": _estimate,
    "plot": _plot,
    "view": _view,
    "calibrate": _calibrate,
    "urdf": _urdf,
}


if __name__ == "__main__":
    raise SystemExit(main())
