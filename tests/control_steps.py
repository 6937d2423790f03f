"""Recorded controller steps: the inputs of closed-loop runs and the commands they gave.

``tests/data/control_steps.npz`` holds, for the force-regulation set-up (the rigid wall moving
5 mm at 1 Hz) and the vessel (insertion, body contacts), every step's inputs to
:meth:`observer.SteeringMPC.step` (tensions, shape, insertion, roll, target, the observer's
estimate) and the command, status and predicted tip path the controller returned. The
inputs are stored in float32 and the commands were computed from those rounded inputs, so a
replay of the stored inputs on a fresh controller reproduces the recorded commands exactly
when the controller computes what it computed then.

Regenerate (after a change that is meant to change the commands)::

    python tests/control_steps.py

It runs the closed loops, rounds their inputs, replays them on a fresh controller and writes
the file.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from observer import ContactEstimate, EstimateStatus, ShapeMeasurement, TipTarget  # noqa: E402
from observer.control import ContactSmoothing, setups  # noqa: E402
from observer.estimate import Contact  # noqa: E402

DATA = Path(__file__).parent / "data" / "control_steps.npz"
#: Recorded runs: name -> (set-up builder, steps [-]). The vessel's body contacts enter the
#: prediction from about 3.6 s. The vessel was recorded linearized at the commanded inputs
#: (``tension_calibration=None``, the set-up's default when it was recorded), without a force
#: margin or backoff and with the contact filter's forces decaying over 0.2 s through failed
#: frames (the defaults then); the tension gains' own tests are in
#: ``tests/test_control_gains.py``.
RUNS = {
    "force": (lambda: setups.force_regulation(duration=0.6), 60),
    "vessel": (
        lambda: setups.vessel_navigation(
            duration=4.5,
            tension_calibration=None,
            force_margin=0.0,
            force_backoff=0.0,
            contact_smoothing=ContactSmoothing(hold_time=0.2),
        ),
        450,
    ),
}
_SHAPE = ShapeMeasurement.__dataclass_fields__
_MAX_CONTACTS = 3


class _Recorder:
    """A controller that keeps each step's inputs."""

    def __init__(self, controller) -> None:  # noqa: ANN001
        self.controller = controller
        self.horizon = controller.horizon
        self.layout = controller.layout
        self.force_limit = controller.force_limit
        self.steps: list[tuple] = []

    def step(self, tensions, shape, insertion, roll, target, estimate):  # noqa: ANN001, ANN201
        """The controller's step; its inputs kept."""
        self.steps.append((tensions, shape, insertion, roll, target, estimate))
        return self.controller.step(tensions, shape, insertion, roll, target, estimate)


def _encode(steps: list[tuple], prefix: str) -> dict[str, np.ndarray]:
    """Stack the steps' inputs into float32 arrays (NaN for an absent field)."""
    out: dict[str, list] = {}

    def put(key: str, value: object) -> None:
        out.setdefault(f"{prefix}/{key}", []).append(value)

    for tensions, shape, insertion, roll, target, estimate in steps:
        put("tensions", tensions)
        put("insertion", insertion)
        put("roll", roll)
        for name in _SHAPE:
            value = getattr(shape, name)
            if value is not None:
                put(f"shape.{name}", np.asarray(value, dtype=float))
        for name in ("position", "force", "position_weight"):
            value = getattr(target, name)
            if value is not None:
                put(f"target.{name}", value)
        contacts = [] if estimate is None else estimate.contacts
        arc = np.full(_MAX_CONTACTS, np.nan)
        position, force = np.full((_MAX_CONTACTS, 3), np.nan), np.full((_MAX_CONTACTS, 3), np.nan)
        covariance = np.full((_MAX_CONTACTS, 3, 3), np.nan)
        arc_std = np.full(_MAX_CONTACTS, np.nan)
        surface = np.full(_MAX_CONTACTS, -1)
        for i, c in enumerate(contacts):
            arc[i], position[i], force[i] = c.arc_length, c.position, c.force
            covariance[i], arc_std[i] = c.force_covariance, c.arc_length_std
            surface[i] = -1 if c.surface is None else c.surface
        put("estimate.count", -1 if estimate is None else len(contacts))
        put("estimate.status", "" if estimate is None else str(estimate.status))
        put("estimate.residual", np.nan if estimate is None else estimate.residual)
        put("estimate.dof", 0 if estimate is None else estimate.dof)
        put("estimate.insertion", 0.0 if estimate is None else estimate.insertion)
        for key, value in [
            ("arc_length", arc),
            ("position", position),
            ("force", force),
            ("force_covariance", covariance),
            ("arc_length_std", arc_std),
            ("surface", surface),
        ]:
            put(f"contact.{key}", value)
    arrays = {}
    for key, values in out.items():
        if key.endswith(("status", "count", "dof", "surface")):
            arrays[key] = np.array(values)
        else:
            arrays[key] = np.array(values, dtype=np.float32)
    return arrays


def decode(data: dict[str, np.ndarray], prefix: str) -> list[tuple]:
    """The steps' inputs ``(tensions, shape, insertion, roll, target, estimate)`` of a run."""

    def get(key: str, k: int) -> np.ndarray | None:
        array = data.get(f"{prefix}/{key}")
        return None if array is None else np.asarray(array[k], dtype=float)

    steps = []
    for k in range(len(data[f"{prefix}/tensions"])):
        shape = ShapeMeasurement(**{name: get(f"shape.{name}", k) for name in _SHAPE})
        target = TipTarget(
            position=get("target.position", k),
            force=get("target.force", k),
            position_weight=get("target.position_weight", k),
        )
        estimate = None
        count = int(data[f"{prefix}/estimate.count"][k])
        if count >= 0:
            contacts = []
            for i in range(count):
                surface = int(data[f"{prefix}/contact.surface"][k, i])
                contacts.append(
                    Contact(
                        arc_length=float(data[f"{prefix}/contact.arc_length"][k, i]),
                        position=np.asarray(data[f"{prefix}/contact.position"][k, i], float),
                        force=np.asarray(data[f"{prefix}/contact.force"][k, i], float),
                        force_covariance=np.asarray(
                            data[f"{prefix}/contact.force_covariance"][k, i], float
                        ),
                        arc_length_std=float(data[f"{prefix}/contact.arc_length_std"][k, i]),
                        surface=None if surface < 0 else surface,
                    )
                )
            estimate = ContactEstimate(
                status=EstimateStatus(str(data[f"{prefix}/estimate.status"][k])),
                contacts=contacts,
                q=np.zeros(0),  # not read by the controller
                tensions=np.zeros(0),
                residual=float(data[f"{prefix}/estimate.residual"][k]),
                dof=int(data[f"{prefix}/estimate.dof"][k]),
                iterations=0,
                solve_time=0.0,
                insertion=float(data[f"{prefix}/estimate.insertion"][k]),
            )
        steps.append(
            (
                get("tensions", k),
                shape,
                float(data[f"{prefix}/insertion"][k]),
                float(data[f"{prefix}/roll"][k]),
                target,
                estimate,
            )
        )
    return steps


def replay(controller, steps: list[tuple]) -> dict[str, np.ndarray]:  # noqa: ANN001
    """Run the steps on ``controller`` (reset first).

    Returns:
        The commands (K, n_tendons + 2), statuses (K,), predicted tips (K, horizon, 3) [m]
        and the contacts each step's prediction held (K,): 0 none, 1 the distal one, 2 body
        contacts, 3 both.
    """
    controller.reset()
    commands, statuses, tips, held = [], [], [], []
    for tensions, shape, insertion, roll, target, estimate in steps:
        command = controller.step(tensions, shape, insertion, roll, target, estimate)
        commands.append(np.concatenate([command.tensions, [command.insertion, command.roll]]))
        statuses.append(str(command.status))
        tips.append(command.predicted_tip_positions)
        lin = controller.last_linearization
        held.append(
            0 if lin is None else int(lin.contact is not None) + 2 * int(lin.body is not None)
        )
    return {
        "commands": np.array(commands),
        "statuses": np.array(statuses),
        "tips": np.array(tips),
        "held": np.array(held),
    }


def main() -> int:
    arrays: dict[str, np.ndarray] = {}
    for name, (build, steps) in RUNS.items():
        setup = build()
        recorder = _Recorder(setup.controller)
        setup.controller = recorder  # type: ignore[assignment]  # duck-typed
        setup.run(np.random.default_rng(0))
        encoded = _encode(recorder.steps[:steps], name)
        arrays.update(encoded)
        result = replay(recorder.controller, decode(encoded, name))
        arrays.update({f"{name}/expected.{key}": value for key, value in result.items()})
        print(f"{name}: {len(recorder.steps[:steps])} steps")
    DATA.parent.mkdir(exist_ok=True)
    np.savez_compressed(DATA, **arrays)
    print(f"wrote {DATA.name}: {DATA.stat().st_size / 1e3:.0f} kB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
