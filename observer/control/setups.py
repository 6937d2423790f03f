"""Ready closed-loop set-ups of the steering benchmarks, examples and demo.

Each function builds a :class:`ClosedLoopSetup`: a plant that differs from the controller's
model (:class:`PlantDifferences`: 4x the links, stiffness +20 %, tendon channel friction the
controller does not know, 1 % tension noise, sensor noise, one step of delay), the controller
(the MPC or the resolved-rate baseline, with the same model and feedback), the observer when
contact forces are fed back, and the reference.

- :func:`tip_tracking`: Back et al.'s four-tendon catheter traces a 10 mm square or circle in
  10 s at 100 Hz, in the plane 3 mm below the straight tip (tensions and insertion).
- :func:`force_regulation`: Yaftian's catheter, its tip on a wall that moves 5 mm at 1 Hz
  along its normal (:func:`models.scenarios.moving_wall`, the wall tilted 60 degrees so that
  it faces the deflected tip), holds 0.2 N by advancing and retracting (insertion) with the
  tendons, the force fed back from the contact observer only (no force sensor). The wall is
  frictionless by default (a wet endocardium; with friction the axial part of the tip force,
  hence the force along the normal, is much less observable from the shape: see
  ``docs/control.md``), rigid or compliant with a stiffness the controller gets wrong.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from models import (
    Catheter,
    ContactSimulator,
    Environment,
    Plane,
    Tissue,
    Vessel,
    presets,
    scenarios,
)

from ..contact_observer import ContactObserver
from ..surface import Surface
from .contact_filter import ContactSmoothing
from .loop import (
    LoopResult,
    PlantDifferences,
    Reference,
    calibrate_catheter,
    controller_catheter,
    plant_catheter,
    run_closed_loop,
)
from .mpc import SteeringMPC
from .resolved_rate import ResolvedRateController
from .tension_gains import TensionCalibration

__all__ = [
    "CONTROLLERS",
    "ClosedLoopSetup",
    "force_regulation",
    "pull_wire_tracking",
    "tip_tracking",
    "vessel_navigation",
]

#: Controllers the set-ups can build: ours and the baseline.
CONTROLLERS = ("mpc", "jacobian")


@dataclass
class ClosedLoopSetup:
    """A closed loop ready to run (see :func:`observer.control.loop.run_closed_loop`).

    Attributes:
        name: Short name.
        description: One sentence.
        simulator: The plant.
        controller: The controller.
        reference: The target over time.
        steps: Steps to run.
        dt: Step [s].
        differences: The plant's differences and the loop's imperfections.
        observer: The contact observer, or ``None`` (free space: the tip is fed back).
        move_obstacles: Moves the walls at a time, or ``None``.
        initial_tensions: Tensions before the first command [N].
        settle_time: Time after which the figures are counted [s].
        normal: Direction the force is regulated along (force set-ups), or ``None``.
    """

    name: str
    description: str
    simulator: ContactSimulator
    controller: SteeringMPC | ResolvedRateController
    reference: Reference
    steps: int
    dt: float
    differences: PlantDifferences
    observer: ContactObserver | None = None
    move_obstacles: Callable[[float], None] | None = None
    initial_tensions: np.ndarray | None = None
    settle_time: float = 1.0
    normal: np.ndarray | None = None
    initial_insertion: float = 0.0

    def run(self, rng: np.random.Generator | None = None, keep_states: bool = False) -> LoopResult:
        """Run the loop (seeded noise) and return its record."""
        return run_closed_loop(
            self.simulator,
            self.controller,
            self.reference,
            self.steps,
            dt=self.dt,
            differences=self.differences,
            observer=self.observer,
            rng=rng or np.random.default_rng(0),
            move_obstacles=self.move_obstacles,
            initial_tensions=self.initial_tensions,
            initial_insertion=self.initial_insertion,
            keep_states=keep_states,
        )


def _plant(
    catheter: Catheter,
    environment: Environment,
    n_links: int,
    differences: PlantDifferences,
    insertion_range: tuple[float, float],
) -> ContactSimulator:
    """The plant: ``catheter`` simulated at ``links_factor`` times the controller's links."""
    return ContactSimulator(
        catheter, environment, n_links * differences.links_factor, insertion_range=insertion_range
    )


def _controller(kind: str, catheter, settings: dict):  # noqa: ANN001, ANN202
    if kind == "mpc":
        return SteeringMPC(catheter, **settings)
    if kind == "jacobian":
        dropped = (
            "qp_solver",
            "move_weight",
            "wall_window",
            "force_response_time",
            "disturbance_gain",
            "co_contraction_weight",
        )
        return ResolvedRateController(
            catheter, **{k: v for k, v in settings.items() if k not in dropped}
        )
    raise ValueError(f"controller: expected one of {CONTROLLERS}, got {kind!r}")


def _path(shape: str, side: float, period: float, height: float) -> Callable[[float], np.ndarray]:
    half = 0.5 * side
    if shape == "circle":
        return lambda t: np.array(
            [half * np.cos(2 * np.pi * t / period), half * np.sin(2 * np.pi * t / period), height]
        )
    if shape != "square":
        raise ValueError(f"shape: expected 'square' or 'circle', got {shape!r}")
    corners = half * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]], dtype=float)

    def square(t: float) -> np.ndarray:
        phase = (t % period) / period * 4.0
        k = min(int(phase), 3)
        xy = corners[k] + (phase - k) * (corners[k + 1] - corners[k])
        return np.array([xy[0], xy[1], height])

    return square


def tip_tracking(
    shape: str = "square",
    controller: str = "mpc",
    *,
    duration: float = 10.0,
    side: float = 10e-3,
    differences: PlantDifferences | None = None,
    n_links: int = 50,
    qp_solver: str = "daqp",
) -> ClosedLoopSetup:
    """Free-space tracking of a square or a circle of ``side`` [m] in ``duration`` [s].

    Back et al.'s catheter (four tendons, 56 mm); the path lies in the plane 3 mm below the
    straight tip, centred on the axis, so that tensions bend the tip across it and insertion
    keeps it in the plane; one lap per 10 s, from the corner (-5, -5) mm.
    """
    differences = differences or PlantDifferences()
    nominal = presets.back2016()
    bounds = (-5e-3, 5e-3)  # [m] insertion
    simulator = _plant(
        plant_catheter(nominal, differences), Environment([]), n_links, differences, bounds
    )
    settings = dict(
        n_links=n_links,
        horizon=10,
        dt=0.01,
        tension_bounds=(0.0, 5.0),
        tension_rate=20.0,
        insertion_bounds=bounds,
        insertion_rate=0.01,
        delay=differences.delay,
        qp_solver=qp_solver,
    )
    path = _path(shape, side, 10.0, nominal.length - 3e-3)
    return ClosedLoopSetup(
        name=f"{shape} tracking",
        description=f"a {1e3 * side:g} mm {shape} in free space, 10 s per lap at 100 Hz",
        simulator=simulator,
        controller=_controller(controller, controller_catheter(nominal), settings),
        reference=Reference(position=path),
        steps=round(duration / 0.01),
        dt=0.01,
        differences=differences,
    )


def pull_wire_tracking(
    shape: str = "square",
    controller: str = "mpc",
    *,
    duration: float = 10.0,
    side: float = 10e-3,
    differences: PlantDifferences | None = None,
    n_links: int = 50,
    qp_solver: str = "daqp",
) -> ClosedLoopSetup:
    """Yu et al.'s set-up: one pull wire, insertion and roll, a square 20 mm off the axis.

    The single-pull-wire ablation catheter (:func:`models.presets.yu_ablation`) traces a
    ``side`` [m] square (or circle) centred 20 mm off the axis, 4 mm below the straight tip,
    one lap in 10 s at 100 Hz: the pull wire sets the distance from the axis, the roll the
    azimuth, the insertion the height. The loop starts with 3 N on the wire.
    """
    differences = differences or PlantDifferences()
    nominal = presets.yu_ablation()
    bounds = (-0.02, 0.03)  # [m] insertion
    simulator = _plant(
        plant_catheter(nominal, differences), Environment([]), n_links, differences, bounds
    )
    settings = dict(
        n_links=n_links,
        horizon=10,
        dt=0.01,
        tension_bounds=(0.0, 10.0),
        tension_rate=20.0,
        insertion_bounds=bounds,
        insertion_rate=0.01,
        roll_rate=1.0,  # [rad/s]
        delay=differences.delay,
        qp_solver=qp_solver,
    )
    centred = _path(shape, side, 10.0, nominal.length - 4e-3)
    offset = np.array([0.02, 0.0, 0.0])  # [m] off the axis, toward the wire's side
    return ClosedLoopSetup(
        name=f"pull-wire {shape}",
        description=f"a {1e3 * side:g} mm {shape} 20 mm off the axis, one pull wire, roll",
        simulator=simulator,
        controller=_controller(controller, controller_catheter(nominal), settings),
        reference=Reference(position=lambda t: centred(t) + offset),
        steps=round(duration / 0.01),
        dt=0.01,
        differences=differences,
        initial_tensions=np.array([3.0]),
    )


def force_regulation(
    controller: str = "mpc",
    *,
    duration: float = 3.0,
    force: float = 0.2,
    amplitude: float = 5e-3,
    wall_stiffness: float | None = None,
    assumed_stiffness: float | None = None,
    friction_coefficient: float = 0.0,
    approach_gap: float = 0.0,
    calibrate: bool = True,
    differences: PlantDifferences | None = None,
    n_links: int = 50,
    qp_solver: str = "daqp",
    seed: int = 5,
) -> ClosedLoopSetup:
    """The tip holds ``force`` [N] on a wall moving ``amplitude`` [m] at 1 Hz along its normal.

    Args:
        controller: ``"mpc"`` or ``"jacobian"``.
        duration: Duration [s].
        force: Target normal force [N].
        amplitude: Amplitude of the wall's motion [m] (its stroke is twice that, see
            :class:`models.scenarios.ObstacleMotion`); 0 for a still wall.
        wall_stiffness: Stiffness of the plant's wall [N/m] (a linear tissue), ``None``: rigid.
        assumed_stiffness: The stiffness the controller assumes [N/m] (``None``: the true one).
        friction_coefficient: Friction of the wall [-].
        approach_gap: Distance of the wall from the tip at the start [m] (0: touching): the
            step from free space to contact.
        calibrate: Give the controller and the observer the stiffness fitted on bench trials
            of the plant (:func:`calibrate_catheter`); ``False``: the nominal one.
        differences: The plant's differences.
        n_links: Links of the controller's and the observer's chains.
        qp_solver: The MPC's backend.
        seed: Seed of the calibration trials' noise.
    """
    differences = differences or PlantDifferences()
    nominal = presets.yaftian()
    plant = plant_catheter(nominal, differences)
    scenario = scenarios.moving_wall(
        plant,
        tilt=np.deg2rad(60.0),
        amplitude=amplitude,
        friction_coefficient=friction_coefficient,
        preload=0.3e-3,
        tension=1.0,
    )
    rigid = scenario.environment.obstacles[0]
    assert isinstance(rigid, Plane)  # the scenario's wall
    normal = np.array(rigid.normal)
    origin = rigid.point - approach_gap * normal
    tissue = None if wall_stiffness is None else Tissue.linear(wall_stiffness)
    wall = Plane(origin, normal, friction_coefficient=friction_coefficient, tissue=tissue)
    motion = scenario.motions[0]

    def move(t: float) -> None:
        wall.set_pose(motion.displacement(t))  # from where it was built

    insertion = (-0.02, 0.01)  # [m]
    simulator = _plant(plant, Environment([wall]), n_links, differences, insertion)
    told = controller_catheter(nominal)
    if calibrate:
        told = calibrate_catheter(plant, told, np.random.default_rng(seed))
    assumed = assumed_stiffness if assumed_stiffness is not None else wall_stiffness
    settings = dict(
        n_links=n_links,
        horizon=10,
        dt=0.01,
        tension_bounds=(0.0, 1.5),  # [N] Yaftian's motor range
        tension_rate=20.0,
        insertion_bounds=insertion,
        insertion_rate=0.08,  # [m/s]: the wall moves at up to 31 mm/s
        delay=differences.delay,
        force_limit=0.4,
        qp_solver=qp_solver,
        wall_window=14,
        wall_stiffness=np.inf if assumed is None else assumed,
        # [s]: force RMSE over seeds 0/1/2 on the rigid wall 0.015/0.017/0.018 N (0.03 s:
        # 0.017/0.019/0.020); a wall assumed half as stiff as it is: 0.018 N (0.012).
        force_response_time=0.02,
    )
    surface = Surface(
        origin, normal, friction_coefficient=friction_coefficient, capture_distance=0.05
    )
    observer = ContactObserver(
        told,
        n_links=n_links,
        max_contacts=1,
        friction_coefficient=friction_coefficient,
        surfaces=[surface],
        insertion_range=insertion,
    )
    stiff = "rigid" if wall_stiffness is None else f"{wall_stiffness:g} N/m"
    if assumed is not None and wall_stiffness is not None and assumed != wall_stiffness:
        stiff += f" (assumed {assumed:g})"
    return ClosedLoopSetup(
        name="force step" if approach_gap > 0 else "force regulation",
        description=(
            f"hold {force:g} N on a {stiff} wall moving {1e3 * amplitude:g} mm at 1 Hz"
            + (f", from {1e3 * approach_gap:g} mm away" if approach_gap > 0 else "")
        ),
        simulator=simulator,
        controller=_controller(controller, told, settings),
        reference=Reference(force=lambda t: force * normal),
        steps=round(duration / 0.01),
        dt=0.01,
        differences=differences,
        observer=observer,
        move_obstacles=move,
        initial_tensions=np.array([1.0, 0.0]),
        settle_time=0.5 if approach_gap == 0 else 0.0,
        normal=normal,
    )


def vessel_navigation(
    controller: str = "mpc",
    *,
    duration: float = 5.0,
    speed: float = 5e-3,
    start_free_length: float = 15e-3,
    differences: PlantDifferences | None = None,
    n_links: int = 50,
    qp_solver: str = "daqp",
    max_contacts: int = 3,
    contact_smoothing: ContactSmoothing | None = ContactSmoothing(),
    disturbance_gain: float = 1.0,
    body_contacts: bool = True,
    move_weight: float = 30.0,
    tension_calibration: TensionCalibration | None = TensionCalibration(),
    calibrate: bool = False,
    calibrate_friction: bool = False,
    seed: int = 5,
    force_margin: float = 0.10,
    force_backoff: float = 2.0,
) -> ClosedLoopSetup:
    """Navigation through the curved vessel: the tip follows its centreline, with body contacts.

    The vessel of :func:`models.scenarios.vessel_insertion` (Back et al.'s catheter, an
    aortic-arch-like bend of 12 mm radius starting 20 mm above the introducer's exit, lumen
    2.5 mm wider than the catheter's radius, wall friction 0.1). The tip's target moves along
    the centreline at ``speed`` [m/s] from ``start_free_length`` [m] above the exit, where the
    catheter starts straight; the controller inserts and steers with the four tendons. The
    body rests on the vessel's wall in the bend: the contact observer (no known surfaces,
    ``max_contacts`` point contacts, the insertion given) reports every contact, and the
    controller predicts with all of them, filtered across frames by ``contact_smoothing``
    (the same for both controllers; ``None``: each frame's contacts as they are). Both
    controllers linearize about the measured shape with ``tension_calibration`` (effective
    tension gains, :mod:`observer.control.tension_gains`; ``None``: at the commanded inputs).
    The plan keeps the contact forces ``force_margin`` [N] below the 0.4 N limit, and
    ``force_backoff`` times each contact's force scatter below that
    (:class:`observer.control.SteeringMPC`). The margin covers the observer's bias: in the
    arch its body force is 0.77 (0.76-0.79) of the plant's, its model softer than the plant
    and without the channels' friction (given the plant's catheter it is 1.00), so a plant
    force at the limit is estimated 0.09 N under it. The backoff covers the plant's force
    moving between frames, measured online by the contact filter (none without
    ``contact_smoothing``; docs/control.md).
    ``calibrate``: give the controller and the observer the stiffness fitted on bench
    trials of the plant (:func:`calibrate_catheter`, trials' noise from ``seed``), as in
    :func:`force_regulation`, and with ``calibrate_friction`` the channels' friction fitted
    on tendon pulls as well; off by default (the tension gains absorb the stiffness in free
    space; with the stiffness the peaks over 7 s were no lower, and with the friction too the
    observer's bias is gone but the tracking was worse, docs/control.md).
    """
    differences = differences or PlantDifferences()
    nominal = presets.back2016()
    plant = plant_catheter(nominal, differences)
    scenario = scenarios.vessel_insertion(plant, start_free_length=start_free_length)
    vessel = scenario.environment.obstacles[0]
    bounds = scenario.insertion_range  # [m]
    simulator = _plant(plant, scenario.environment, n_links, differences, bounds)
    told = controller_catheter(nominal)
    if calibrate_friction and not calibrate:
        raise ValueError(
            "calibrate_friction: the friction is fitted with the stiffness; give calibrate=True"
        )
    if calibrate:
        told = calibrate_catheter(
            plant, told, np.random.default_rng(seed), friction=calibrate_friction
        )
    settings = dict(
        n_links=n_links,
        horizon=10,
        dt=0.01,
        tension_bounds=(0.0, 5.0),
        tension_rate=20.0,
        insertion_bounds=bounds,
        insertion_rate=0.02,  # [m/s]: four times the path's speed
        delay=differences.delay,
        force_limit=0.4,
        force_margin=force_margin,
        # The scatter is measured by the contact filter: without it, no backoff.
        force_backoff=force_backoff if contact_smoothing is not None else 0.0,
        qp_solver=qp_solver,
        contact_smoothing=contact_smoothing,
        disturbance_gain=disturbance_gain,
        body_contacts=body_contacts,
        tension_calibration=tension_calibration,
        # [-]: a full-rate move (0.2 N, 0.2 mm per step) costs as much as a 0.55 mm tip
        # error. In the bend the plant's tip answers a tendon up to twice, or an eighth of,
        # what the model says (perturbing the plant's tensions): a plan that moves at full
        # rate on such a model swings from step to step.
        move_weight=move_weight,
        # [1/N]: in the bend an antagonist's pull only presses the body on the wall.
        co_contraction_weight=10.0,
    )
    observer = ContactObserver(
        told,
        n_links=n_links,
        max_contacts=max_contacts,
        friction_coefficient=vessel.friction_coefficient,
        insertion_range=bounds,
    )
    assert isinstance(vessel, Vessel)  # the scenario's vessel
    below = -float(vessel.centerline[0, 2])  # [m]: the centreline starts below the exit

    def path(t: float) -> np.ndarray:
        return np.asarray(vessel.point_at(below + start_free_length + speed * t))

    return ClosedLoopSetup(
        name="vessel navigation",
        description=(
            f"the tip along the centreline of a {1e3 * 12e-3:g} mm bend at "
            f"{1e3 * speed:g} mm/s, inserting, with body contacts"
        ),
        simulator=simulator,
        controller=_controller(controller, told, settings),
        reference=Reference(position=path),
        steps=round(duration / 0.01),
        dt=0.01,
        differences=differences,
        observer=observer,
        initial_insertion=bounds[0],
        settle_time=0.5,
    )
