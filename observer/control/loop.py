"""Closed-loop simulation: a plant that differs from the controller's model, sensors, delay.

The plant is a :class:`models.ContactSimulator` of a catheter that is not the controller's:
more links, another bending stiffness, tendon channel friction the controller does not know.
Each step, the plant is solved at the command issued ``delay + 1`` steps before (with actuator
noise on the tensions), simulated sensors read it (:func:`models.sensors.read_state`), the
observer estimates its contacts if one is given, and the controller computes the next command
from the readings only. Every number the loop reports about the truth (tip, contact forces)
comes from the plant, never from the controller or the observer.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from models import (
    Catheter,
    ContactSimulator,
    ConvergenceError,
    LoadDeflectionTrial,
    PointLoad,
    fit_section_stiffness,
    sensors,
)

from ..contact_observer import ContactObserver
from ..measurement import ShapeMeasurement
from .command import ControlStatus, SteeringCommand
from .target import TipTarget

__all__ = [
    "LoopResult",
    "PlantDifferences",
    "PlantFailure",
    "Reference",
    "calibrate_catheter",
    "controller_catheter",
    "plant_catheter",
    "read_sensors",
    "run_closed_loop",
]


@dataclass(frozen=True)
class PlantDifferences:
    """How the plant differs from the controller's model, and the loop's imperfections.

    Attributes:
        links_factor: Plant links per controller link [-].
        stiffness_factor: Plant bending and torsional stiffness over the nominal [-].
        channel_friction: Tendon channel friction coefficient of the plant [-] (the
            controller's catheter has none).
        tension_noise: Relative actuator noise on the applied tensions, and of their reading [-].
        position_std: Noise of the tracked points [m].
        curvature_std: Noise of the FBG curvatures [1/m].
        tip_position_std: Noise of the EM tip position [m].
        delay: Steps of latency beyond the one of sampling [-].
    """

    links_factor: int = 4
    stiffness_factor: float = 1.2
    channel_friction: float = 0.1
    tension_noise: float = 0.01
    position_std: float = 1e-4
    curvature_std: float = 0.05
    tip_position_std: float = 1e-4
    delay: int = 1


def plant_catheter(catheter: Catheter, differences: PlantDifferences) -> Catheter:
    """The plant's catheter: stiffness scaled, the tendon channels given friction."""
    k = differences.stiffness_factor
    sections = tuple(
        replace(
            s,
            bending_stiffness=k * s.bending_stiffness,
            torsional_stiffness=k * s.torsional_stiffness,
        )
        for s in catheter.sections
    )
    tendons = tuple(
        replace(t, friction_coefficient=differences.channel_friction) for t in catheter.tendons
    )
    return replace(catheter, sections=sections, tendons=tendons)


def calibrate_catheter(  # noqa: PLR0913
    plant: Catheter,
    told: Catheter,
    rng: np.random.Generator,
    *,
    friction: bool = False,
    n_links: int = 200,
    position_std: float = 1e-4,
) -> Catheter:
    """The catheter ``told`` with its bending stiffness (and channel friction) fitted on the bench.

    The trials are what a bench calibration does before a procedure: tip forces of known
    weight in four directions with the tendons slack (the stiffness alone), and, with
    ``friction``, each tendon pulled to bend the catheter by about 0.5 and 1 rad (the
    capstan friction of its channel lowers the tension along the bend); tracked points with
    ``position_std`` noise, simulated on the plant's finer chain. The fit is
    :func:`models.fit_section_stiffness` on the controller's chain, with ``fit_friction``.

    Raises:
        models.ConvergenceError: If the fit fails.
    """
    chain = plant.discretize(n_links)
    length = plant.length
    s = np.linspace(length / 16, length, 16)
    force = 0.3 * min(x.bending_stiffness for x in plant.sections) / length**2  # [N]: ~0.3 rad
    slack = np.zeros(plant.n_tendons)
    cases: list[tuple[np.ndarray, list[PointLoad]]] = []
    for angle in np.arange(4) * np.pi / 2:
        load = PointLoad(length, force=force * np.array([np.cos(angle), np.sin(angle), 0.0]))
        cases.append((slack, [load]))
    if friction:
        # Tension for a bend of 1 rad by the told stiffness, T r integral(ds / EI) = 1 over
        # the whole length (a tendon anchored before the tip bends the catheter less).
        compliance = sum(x.length / x.bending_stiffness for x in told.sections)  # [1/(N*m)]
        for j, tendon in enumerate(told.tendons):
            for bend in (0.5, 1.0):  # [rad]
                tensions = slack.copy()
                tensions[j] = bend / (tendon.offset * compliance)
                cases.append((tensions, []))
    trials = []
    for tensions, loads in cases:
        eq = chain.solve_statics(tensions, loads)
        measured = sensors.read_positions(eq, s, position_std, rng)
        trials.append(LoadDeflectionTrial(tensions, loads, s, measured, position_std))
    estimate = fit_section_stiffness(told, trials, fit_friction=friction)
    if not estimate.success:
        raise ConvergenceError(
            f"catheter calibration failed: {estimate.message}", residual=np.inf, iterations=0
        )
    return estimate.catheter


def controller_catheter(catheter: Catheter) -> Catheter:
    """The nominal catheter without tendon friction: what the controller is told."""
    tendons = tuple(replace(t, friction_coefficient=0.0) for t in catheter.tendons)
    return replace(catheter, tendons=tendons)


@dataclass(frozen=True)
class Reference:
    """What the tip should do over time.

    Attributes:
        position: Tip position target at a time [s] -> (3,) [m], or ``None``.
        force: Contact force target at a time [s] -> (3,) [N], or ``None``.
        position_weight: Weight per axis of the position error (see :class:`TipTarget`).
    """

    position: Callable[[float], np.ndarray] | None = None
    force: Callable[[float], np.ndarray] | None = None
    position_weight: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def target(self, times: np.ndarray) -> TipTarget:
        """The :class:`TipTarget` with one row per time [s]."""
        position = None if self.position is None else np.array([self.position(t) for t in times])
        force = None if self.force is None else np.array([self.force(t) for t in times])
        weight = np.array(self.position_weight, dtype=float)
        return TipTarget(position=position, force=force, position_weight=weight)


@dataclass(frozen=True)
class PlantFailure:
    """A plant step that did not converge: where the closed loop stopped.

    Attributes:
        step: Index of the step [-] (the result holds the steps before it).
        time: Its time [s].
        message: The plant solver's message.
        inputs: The (tensions [N], insertion [m], roll [rad]) it was asked to apply.
    """

    step: int
    time: float
    message: str
    inputs: tuple[np.ndarray, float, float]


@dataclass
class LoopResult:
    """The record of one closed-loop run (truth from the plant).

    Attributes:
        times: Step times [s], (K,).
        tips: True tip positions, (K, 3) [m].
        position_targets: Position target at each time, (K, 3) [m] (NaN without one).
        true_forces: Sum of the plant's contact forces near the tip, (K, 3) [N].
        estimated_forces: The observer's estimate of the tip force, (K, 3) [N] (NaN without).
        force_targets: Force target at each time, (K, 3) [N] (NaN without one).
        commands: Commanded input vectors, (K, n_u).
        applied_tensions: Tensions the plant received, (K, n_tendons) [N].
        statuses: Controller status of each step.
        step_times: Controller step wall times [s], (K,).
        qp_times: QP solve wall times [s], (K,).
        predicted_tips: The controller's predicted tip paths, (K, horizon, 3) [m].
        insertions: Applied insertions [m], (K,).
        max_contact_forces: Largest true contact force norm, (K,) [N]: any patch of contacts
            (:func:`patch_forces`), or the sum of those near the tip (a compliant wall spreads
            the tip's force).
        states: The plant states, if kept.
        estimated_contacts: The observer's contacts at each step, as (position [m],
            force [N]) pairs in the base frame (an empty list without an observer).
        plant_failure: The plant step that failed (:class:`PlantFailure`; the run stopped
            there and K counts the steps before it), or ``None``.
    """

    times: np.ndarray
    tips: np.ndarray
    position_targets: np.ndarray
    true_forces: np.ndarray
    estimated_forces: np.ndarray
    force_targets: np.ndarray
    commands: np.ndarray
    applied_tensions: np.ndarray
    statuses: list[ControlStatus]
    step_times: np.ndarray
    qp_times: np.ndarray
    predicted_tips: np.ndarray
    insertions: np.ndarray
    max_contact_forces: np.ndarray
    states: list = field(default_factory=list)
    estimated_contacts: list = field(default_factory=list)
    plant_failure: PlantFailure | None = None

    @property
    def estimated_counts(self) -> np.ndarray:
        """Number of contacts the observer reported at each step, (K,)."""
        return np.array([len(c) for c in self.estimated_contacts], dtype=int)

    @property
    def completed(self) -> bool:
        """Whether every step ran (no plant failure)."""
        return self.plant_failure is None

    def tip_errors(self) -> np.ndarray:
        """Distance of the true tip from the position target at each step, (K,) [m]."""
        return np.linalg.norm(self.tips - self.position_targets, axis=1)

    def force_errors(self) -> np.ndarray:
        """True force along the target's direction minus the target's norm, (K,) [N]."""
        norm = np.linalg.norm(self.force_targets, axis=1)
        direction = self.force_targets / np.where(norm > 0, norm, 1.0)[:, None]
        return np.sum(self.true_forces * direction, axis=1) - norm


def run_closed_loop(  # noqa: PLR0913
    simulator: ContactSimulator,
    controller,  # noqa: ANN001 - SteeringMPC or a baseline with the same step()
    reference: Reference,
    steps: int,
    *,
    dt: float = 0.01,
    differences: PlantDifferences | None = None,
    observer: ContactObserver | None = None,
    rng: np.random.Generator | None = None,
    move_obstacles: Callable[[float], None] | None = None,
    initial_tensions: np.ndarray | None = None,
    initial_insertion: float = 0.0,
    sensor_points: int = 16,
    keep_states: bool = False,
) -> LoopResult:
    """Run the loop for ``steps`` steps of ``dt`` and record the truth.

    Args:
        simulator: The plant (its catheter should differ from the controller's: see
            :func:`plant_catheter`).
        controller: The controller; ``controller.step(tensions, shape, insertion, roll,
            target, estimate)`` returns a :class:`SteeringCommand`.
        reference: The target over time.
        steps: Number of steps.
        dt: Step [s].
        differences: Noise and delay (:class:`PlantDifferences`; its plant-model fields are
            for building ``simulator``).
        observer: Contact observer fed with the readings (its estimate goes to the controller).
        rng: Random generator of the noise.
        move_obstacles: Called with the time before each plant solve (a moving wall).
        initial_tensions: Tensions applied before the first command [N].
        initial_insertion: Insertion before the first command [m].
        sensor_points: Tracked points (and FBG gratings) along the free length.
        keep_states: Keep every plant state in the result (for viewers).
    """
    differences = differences or PlantDifferences()
    rng = rng or np.random.default_rng(0)
    n_t = simulator.catheter.n_tendons
    tensions0 = np.zeros(n_t) if initial_tensions is None else np.asarray(initial_tensions, float)
    queue = [(tensions0, initial_insertion, 0.0)] * (differences.delay + 1)
    horizon = controller.horizon
    records: dict[str, list] = {
        key: [] for key in LoopResult.__dataclass_fields__ if key != "plant_failure"
    }
    failure = None
    for k in range(steps):
        t = k * dt
        if move_obstacles is not None:
            move_obstacles(t)
        tensions, insertion, roll = queue[0]
        noisy = tensions * (1.0 + differences.tension_noise * rng.standard_normal(n_t))
        applied = np.maximum(noisy, 0.0)
        try:
            state = simulator.solve(applied, insertion=insertion, roll=roll)
        except ConvergenceError as error:
            # The plant has no state at these inputs: the run ends here, reported as the
            # plant's failure (not the controller's), with the steps before it kept.
            failure = PlantFailure(k, t, str(error), (tensions, insertion, roll))
            break
        shape, readings = read_sensors(state, sensor_points, differences, rng)
        estimate = None
        if observer is not None:
            estimate = observer.estimate(readings.tensions, shape, insertion=insertion)
        times = t + dt * (np.arange(horizon) + 1 + differences.delay)
        command: SteeringCommand = controller.step(
            readings.tensions,
            shape,
            insertion=insertion,
            roll=roll,
            target=reference.target(times),
            estimate=estimate,
        )
        queue = queue[1:] + [(command.tensions, command.insertion, command.roll)]
        _record(records, t, state, reference, estimate, command, applied, insertion, horizon)
        if keep_states:
            records["states"].append(state)
    arrays = {
        key: (values if key in ("statuses", "states", "estimated_contacts") else np.array(values))
        for key, values in records.items()
    }
    return LoopResult(**arrays, plant_failure=failure)  # type: ignore[arg-type]  # recorded above


def read_sensors(state, count: int, differences: PlantDifferences, rng: np.random.Generator):  # noqa: ANN001, ANN201
    """Simulated readings of a plant state: the shape measurement (and the raw readings).

    ``count`` tracked points (the last at the tip) and FBG gratings along the free length,
    with the noise of ``differences``.
    """
    free = state.equilibrium.free_length
    s = np.linspace(free / count, free, count)
    s_fbg = np.linspace(free / (2 * count), free * (1 - 1 / (2 * count)), count)
    readings = sensors.read_state(
        state,
        s,
        s_fbg,
        rng=rng,
        position_std=differences.position_std,
        curvature_std=differences.curvature_std,
        tip_position_std=differences.tip_position_std,
        tension_relative_std=differences.tension_noise,
    )
    fields = readings.shape_measurement(tip=True)
    fields.pop("tip_rotation")
    fields.pop("tip_rotation_std")
    return ShapeMeasurement(**fields), readings  # type: ignore[arg-type]  # its keywords


#: Plant contacts on one obstacle closer than this along the catheter are one patch [m]: the
#: plant's 0.3 mm sample spacing splits one contact over neighbouring points.
PATCH_LENGTH = 1e-3


def patch_forces(contacts) -> list[float]:  # noqa: ANN001
    """The force of each contact patch of a plant state [N] (norm of the patch's summed force).

    A patch: contacts on the same obstacle whose arc lengths follow each other within
    :data:`PATCH_LENGTH`. A body contact that the plant's discretization spreads over two
    neighbouring sample points presses the wall with their sum, not with either alone.
    """
    ordered = sorted(contacts, key=lambda c: (c.obstacle, c.arc_length))
    patches: list[np.ndarray] = []
    last = None
    for c in ordered:
        if last is not None and c.obstacle == last.obstacle:
            if c.arc_length - last.arc_length < PATCH_LENGTH:
                patches[-1] = patches[-1] + c.force
                last = c
                continue
        patches.append(np.array(c.force, dtype=float))
        last = c
    return [float(np.linalg.norm(f)) for f in patches]


def _record(records, t, state, reference, estimate, command, applied, insertion, horizon) -> None:  # noqa: ANN001
    nan3 = np.full(3, np.nan)
    tip = state.equilibrium.tip_position
    free = state.equilibrium.free_length
    near = [c.force for c in state.contacts if c.arc_length >= free - 0.1 * free]
    forces = patch_forces(state.contacts)
    estimated = nan3
    if estimate is not None and estimate.contacts:
        distal = max(estimate.contacts, key=lambda c: c.arc_length)
        estimated = distal.force
    records["estimated_contacts"].append(
        [] if estimate is None else [(c.position, c.force) for c in estimate.contacts]
    )
    records["times"].append(t)
    records["tips"].append(tip)
    records["position_targets"].append(
        nan3 if reference.position is None else reference.position(t)
    )
    records["true_forces"].append(np.sum(near, axis=0) if near else np.zeros(3))
    records["estimated_forces"].append(estimated)
    records["force_targets"].append(nan3 if reference.force is None else reference.force(t))
    records["commands"].append(
        np.concatenate([command.tensions, [command.insertion, command.roll]])
    )
    records["applied_tensions"].append(applied)
    records["statuses"].append(command.status)
    records["step_times"].append(command.solve_time)
    records["qp_times"].append(command.qp_time)
    records["predicted_tips"].append(np.array(command.predicted_tip_positions)[:horizon])
    records["insertions"].append(insertion)
    # The safety limit is on what the tissue feels: a compliant wall spreads the tip's force
    # over neighbouring points of the cap, so their sum counts, as does each patch.
    tip_total = float(np.linalg.norm(np.sum(near, axis=0))) if near else 0.0
    records["max_contact_forces"].append(max([tip_total, *forces]))
