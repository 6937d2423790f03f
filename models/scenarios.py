r"""Contact scenarios: a catheter, its environment and its inputs over time, ready to simulate.

Each function builds a fresh :class:`Scenario` (its obstacles are its own, so moving them does
not affect another scenario) with what a user needs to run it through a
:class:`models.ContactSimulator`: the catheter, the :class:`models.Environment`, the simulator
settings (links, insertion range) and the inputs as functions of time, the tendon tensions
:math:`T(t)` [N], the insertion :math:`d(t)` [m], the roll :math:`\phi(t)` [rad] and the
rigid motion of obstacles. Time [s] is a label of the quasi-static states: each step is an
equilibrium, and the simulator carries friction and warm starts from one step to the next.

- :func:`press_wall`: Yaftian's catheter bends toward a rigid wall ahead of its deflected tip
  under a tension ramp and presses on it (friction 0.2).
- :func:`moving_wall`: the tip on a wall that moves sinusoidally, 1 Hz and 5 mm, the motion of
  the atrial wall with the heartbeat.
- :func:`vessel_insertion`: insertion through an aortic-arch-like vessel (a 180-degree bend of
  12 mm radius), steered by a tendon, with contacts along the body.
- :func:`atrium`: a catheter inserted and bent inside a sphere seen from inside (an atrium).

Example:
    >>> from models import scenarios
    >>> scenario = scenarios.press_wall(steps=6)
    >>> simulator = scenario.simulator()
    >>> forces = [state.total_contact_force for _, state in scenario.run(simulator)]
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from ._validation import finite_array, finite_float, nonnegative_float, positive_float
from .catheter import Catheter
from .environment import Environment
from .exceptions import ParameterError
from .obstacles import Plane, Sphere, Vessel
from .simulator import ContactSimulator, SimulationState

__all__ = [
    "ObstacleMotion",
    "Scenario",
    "ScenarioInputs",
    "Schedule",
    "atrium",
    "moving_wall",
    "press_wall",
    "vessel_insertion",
]


@dataclass(frozen=True, eq=False)
class Schedule:
    """A piecewise-linear input over time, held at its end values outside its time span.

    Attributes:
        times: Increasing knot times, shape (K,) [s].
        values: Value at each knot, shape (K,) for a scalar input or (K, n) for a vector one
            (units of the input: [N] for tensions, [m] for insertion, [rad] for roll).
    """

    times: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        times = finite_array(self.times, "times", [None])
        if times.size < 1 or np.any(np.diff(times) <= 0.0):
            raise ParameterError(f"times: expected increasing knot times, got {times}")
        ndim = max(int(np.ndim(self.values)), 1)  # type: ignore[arg-type]  # checked below
        values = finite_array(self.values, "values", [times.size] + [None] * (ndim - 1))
        if values.ndim > 2:
            raise ParameterError(f"values: expected shape (K,) or (K, n), got {values.shape}")
        for array in (times, values):
            array.setflags(write=False)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)

    @classmethod
    def constant(cls, value: object) -> Schedule:
        """The same value at all times (a scalar or a vector)."""
        return cls(np.zeros(1), np.asarray(value, dtype=float)[None])

    def __call__(self, time: float) -> np.ndarray:
        """The input at ``time`` [s]: a 0-d array for a scalar input, (n,) for a vector."""
        t = finite_float(time, "time")
        if self.values.ndim == 1:
            return np.asarray(np.interp(t, self.times, self.values))
        return np.array([np.interp(t, self.times, column) for column in self.values.T])


@dataclass(frozen=True, eq=False)
class ObstacleMotion:
    r"""Sinusoidal translation of one obstacle, starting from its initial place.

    The displacement of the obstacle's reference point from where it was built is

    .. math::

        u(t) = a \bigl(1 - \cos(2\pi f t)\bigr)\, e,

    so the obstacle starts at rest at one end of its stroke (where the catheter can start clear
    of it), oscillates with amplitude :math:`a` about :math:`a e` and reaches :math:`2 a e` at
    half a period.

    Attributes:
        obstacle: Index of the obstacle in ``Environment.obstacles``.
        direction: Unit direction :math:`e` of the motion, base frame, shape (3,).
        amplitude: Amplitude :math:`a` [m], >= 0.
        frequency: Frequency :math:`f` [Hz], > 0.
        origin: The obstacle's reference point at zero displacement, base frame, (3,) [m].
    """

    obstacle: int
    direction: np.ndarray
    amplitude: float
    frequency: float
    origin: np.ndarray

    def displacement(self, time: float) -> np.ndarray:
        """Displacement :math:`u(t)` of the reference point at ``time`` [s], (3,) [m]."""
        phase = 2.0 * np.pi * self.frequency * finite_float(time, "time")
        return self.amplitude * (1.0 - np.cos(phase)) * self.direction

    def position(self, time: float) -> np.ndarray:
        """Where the reference point (a plane's point, a sphere's centre) is at ``time``, [m]."""
        return self.origin + self.displacement(time)


@dataclass(frozen=True)
class ScenarioInputs:
    """The actuator inputs of one step.

    Attributes:
        tensions: Proximal tendon tensions, one per tendon [N].
        insertion: Insertion out of the introducer [m].
        roll: Roll about the base axis [rad].
    """

    tensions: np.ndarray
    insertion: float
    roll: float


@dataclass(frozen=True, eq=False)
class Scenario:
    """A catheter in an environment with its inputs over time.

    Attributes:
        name: Short name of the scenario.
        description: What happens, in one sentence.
        catheter: The catheter.
        environment: Its obstacles (moved by :meth:`move_obstacles`).
        times: The time steps to simulate, increasing, shape (N,) [s].
        tensions: Tendon tensions over time [N], a :class:`Schedule` of (n_tendons,) values.
        insertion: Insertion over time [m], a scalar :class:`Schedule`.
        roll: Roll over time [rad], a scalar :class:`Schedule`.
        motions: Rigid motions of obstacles over time.
        n_links: Links of the simulator's chain over the catheter's nominal length.
        insertion_range: Smallest and largest insertion of the simulator [m].
    """

    name: str
    description: str
    catheter: Catheter
    environment: Environment
    times: np.ndarray
    tensions: Schedule
    insertion: Schedule
    roll: Schedule
    motions: tuple[ObstacleMotion, ...] = ()
    n_links: int = 50
    insertion_range: tuple[float, float] = (0.0, 0.0)
    _initial: list = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        poses = [(o.position, o.rotation) for o in self.environment.obstacles]
        self._initial.extend(poses)

    def inputs(self, time: float) -> ScenarioInputs:
        """Tensions [N], insertion [m] and roll [rad] at ``time`` [s]."""
        return ScenarioInputs(
            self.tensions(time), float(self.insertion(time)), float(self.roll(time))
        )

    def move_obstacles(self, time: float) -> None:
        """Put every moving obstacle where it is at ``time`` [s] (``obstacle.set_pose``)."""
        for motion in self.motions:
            obstacle = self.environment.obstacles[motion.obstacle]
            initial, rotation = self._initial[motion.obstacle]
            obstacle.set_pose(initial + motion.displacement(time), rotation)

    def reset(self) -> None:
        """Put the obstacles back where they were built."""
        for obstacle, (position, rotation) in zip(
            self.environment.obstacles, self._initial, strict=True
        ):
            obstacle.set_pose(position, rotation)

    def simulator(self, n_links: int | None = None, **options: object) -> ContactSimulator:
        """A fresh :class:`models.ContactSimulator` with this scenario's settings.

        Args:
            n_links: Links of the chain; ``None`` for :attr:`n_links`.
            **options: Further keyword arguments of the simulator (``samples_per_link``,
                ``tolerance``, ...).
        """
        return ContactSimulator(
            self.catheter,
            self.environment,
            self.n_links if n_links is None else n_links,
            insertion_range=self.insertion_range,
            **options,  # type: ignore[arg-type]  # forwarded as given; the simulator checks them
        )

    def run(
        self,
        simulator: ContactSimulator | None = None,
        times: np.ndarray | None = None,
        *,
        raise_on_failure: bool = True,
    ) -> Iterator[tuple[float, SimulationState]]:
        """Simulate the steps: move the obstacles, solve, yield ``(time, state)``.

        Args:
            simulator: The simulator to step (it keeps its warm start and stick points); ``None``
                for a fresh :meth:`simulator`. It must be built on :attr:`environment`.
            times: Times to simulate [s]; ``None`` for :attr:`times`.
            raise_on_failure: Passed to :meth:`models.ContactSimulator.solve`.

        Yields:
            The time [s] and the state of each step.
        """
        sim = self.simulator() if simulator is None else simulator
        if sim.environment is not self.environment:
            raise ParameterError(
                "simulator: expected a simulator of this scenario's environment "
                "(build it with scenario.simulator())"
            )
        steps = self.times if times is None else finite_array(times, "times", [None])
        for time in steps:
            self.move_obstacles(float(time))
            step = self.inputs(float(time))
            state = sim.solve(
                step.tensions, step.insertion, step.roll, raise_on_failure=raise_on_failure
            )
            yield float(time), state

    def straight_positions(self, n_points: int = 64) -> np.ndarray:
        """The straight catheter out of the introducer at the first step, (n_points, 3) [m].

        What the simulator starts from; ``environment.check_clear(points, radius)`` passes on
        it for every scenario of this module.
        """
        free = self.catheter.length + float(self.insertion(float(self.times[0])))
        points = np.zeros((n_points, 3))
        points[:, 2] = np.linspace(0.0, free, n_points)
        return points


# ------------------------------------------------------------------------------ helpers
def _steps(duration: float, steps: int) -> np.ndarray:
    duration = positive_float(duration, "duration")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 2:
        raise ParameterError(f"steps: expected an integer >= 2, got {steps!r}")
    return np.linspace(0.0, duration, steps)


def _tendon_tensions(catheter: Catheter, tendon: int, values: np.ndarray) -> np.ndarray:
    """(K, n_tendons) tensions with ``values`` (K,) on ``tendon`` and zero on the others."""
    if isinstance(tendon, bool) or not isinstance(tendon, int):
        raise ParameterError(f"tendon: expected an integer index, got {tendon!r}")
    if not 0 <= tendon < catheter.n_tendons:
        raise ParameterError(
            f"tendon: expected an index in [0, {catheter.n_tendons - 1}] (the catheter's "
            f"tendons), got {tendon}"
        )
    tensions = np.zeros((values.size, catheter.n_tendons))
    tensions[:, tendon] = values
    return tensions


def _catheter(catheter: Catheter | None, default: Callable[[], Catheter]) -> Catheter:
    if catheter is None:
        return default()
    if not isinstance(catheter, Catheter):
        raise ParameterError(f"catheter: expected a models.Catheter, got {type(catheter).__name__}")
    return catheter


def _checked(scenario: Scenario) -> Scenario:
    """Refuse a scenario whose straight start is inside a rigid obstacle (names where)."""
    radius = 0.5 * scenario.catheter.outer_diameter
    points = scenario.straight_positions()
    scenario.environment.check_clear(points, radius, where=points[:, 2])
    return scenario


def _tilted_normal(tilt: float) -> np.ndarray:
    """Wall normal toward the catheter: -x turned by ``tilt`` [rad] toward -z."""
    return np.array([-np.cos(tilt), 0.0, -np.sin(tilt)])


# ---------------------------------------------------------------------------- scenarios
def press_wall(
    catheter: Catheter | None = None,
    *,
    gap: float = 1.0e-3,
    tilt: float = np.pi / 6,
    friction_coefficient: float = 0.2,
    max_tension: float = 1.5,
    tendon: int = 0,
    duration: float = 3.0,
    steps: int = 31,
    n_links: int = 50,
) -> Scenario:
    """The tip pressed on a rigid wall ahead of its deflected tip by a tension ramp.

    The tendon bends the catheter toward +x. The wall's normal is -x turned by ``tilt`` toward
    -z (0: a wall parallel to the straight catheter; pi/2: a wall facing the tip head-on), and
    the wall is placed where the tip's centreline touches it at the lateral deflection ``gap``
    (the tube, of the catheter's outer radius, then rests on it). The tension ramps linearly
    from 0 to ``max_tension`` over ``duration``: with Yaftian's catheter and the defaults, the
    tip touches at about 0.6 N and is pressed with about 0.05 N at 1.5 N.

    Args:
        catheter: The catheter; ``None`` for Yaftian's (:func:`models.presets.yaftian`).
        gap: Lateral tip deflection at which the tip touches [m], > 0.
        tilt: Angle of the wall's normal from -x toward -z [rad], in [0, pi/2).
        friction_coefficient: Coulomb friction of the wall [-], >= 0.
        max_tension: Tension at the end of the ramp [N], > 0.
        tendon: Index of the pulled tendon.
        duration: Duration of the ramp [s], > 0 (quasi-static: a label of the steps).
        steps: Number of steps, >= 2.
        n_links: Links of the simulator's chain.

    Returns:
        The scenario; the wall is ``environment.obstacles[0]``.

    Raises:
        ParameterError: If an argument is out of range.
    """
    from . import presets

    catheter = _catheter(catheter, presets.yaftian)
    gap = positive_float(gap, "gap")
    tilt = _tilt(tilt)
    radius = 0.5 * catheter.outer_diameter
    normal = _tilted_normal(tilt)
    touch = np.array([gap, 0.0, catheter.length])
    wall = Plane(
        touch - radius * normal,
        normal,
        friction_coefficient=nonnegative_float(friction_coefficient, "friction_coefficient"),
    )
    times = _steps(duration, steps)
    ramp = positive_float(max_tension, "max_tension") * times / times[-1]
    return _checked(
        Scenario(
            name="press_wall",
            description="a tension ramp presses the tip on a rigid wall ahead of it",
            catheter=catheter,
            environment=Environment([wall]),
            times=times,
            tensions=Schedule(times, _tendon_tensions(catheter, tendon, ramp)),
            insertion=Schedule.constant(0.0),
            roll=Schedule.constant(0.0),
            n_links=n_links,
        )
    )


def moving_wall(
    catheter: Catheter | None = None,
    *,
    tension: float = 1.0,
    amplitude: float = 5.0e-3,
    frequency: float = 1.0,
    preload: float = 0.5e-3,
    tilt: float = np.pi / 6,
    friction_coefficient: float = 0.2,
    tendon: int = 0,
    periods: float = 1.0,
    steps_per_period: int = 50,
    n_links: int = 50,
) -> Scenario:
    r"""The bent tip on a wall that moves sinusoidally along its normal (the beating atrium).

    The tendon holds a constant ``tension``. The wall (normal as in :func:`press_wall`) starts
    at the far end of its stroke, where it is ``preload`` into the free tip's position (so the
    tip rests on it from the first step), and moves toward the catheter by
    :math:`a (1 - \cos 2\pi f t)` (:class:`ObstacleMotion`): amplitude ``amplitude`` about its
    mean, up to :math:`2a` beyond its start. Its position at time ``t`` is
    ``scenario.motions[0].position(t)``; :meth:`Scenario.move_obstacles` puts it there.

    Args:
        catheter: The catheter; ``None`` for Yaftian's.
        tension: Constant tension of the pulled tendon [N], >= 0.
        amplitude: Amplitude of the wall's motion [m], >= 0 (5 mm: the atrial wall).
        frequency: Frequency of the motion [Hz], > 0 (1 Hz: 60 beats per minute).
        preload: Depth of the wall into the free tip's position at the start [m], >= 0; small
            enough that the straight catheter starts clear of the wall.
        tilt: Angle of the wall's normal from -x toward -z [rad], in [0, pi/2).
        friction_coefficient: Coulomb friction of the wall [-], >= 0.
        tendon: Index of the pulled tendon.
        periods: Simulated duration in periods of the motion, > 0.
        steps_per_period: Steps per period, >= 2 (50: 20 ms steps at 1 Hz).
        n_links: Links of the simulator's chain.

    Returns:
        The scenario; the wall is ``environment.obstacles[0]``.

    Raises:
        ParameterError: If an argument is out of range, or the straight catheter would start
            inside the wall (too large a ``preload``).
    """
    from . import presets

    catheter = _catheter(catheter, presets.yaftian)
    radius = 0.5 * catheter.outer_diameter
    normal = _tilted_normal(_tilt(tilt))
    pulled = _tendon_tensions(catheter, tendon, np.array([nonnegative_float(tension, "tension")]))
    free_tip = catheter.discretize(n_links).solve_statics(pulled[0]).tip_position
    depth = nonnegative_float(preload, "preload")
    wall = Plane(
        free_tip - (radius - depth) * normal,
        normal,
        friction_coefficient=nonnegative_float(friction_coefficient, "friction_coefficient"),
    )
    frequency = positive_float(frequency, "frequency")
    if isinstance(steps_per_period, bool) or not isinstance(steps_per_period, int):
        raise ParameterError(f"steps_per_period: expected an integer, got {steps_per_period!r}")
    count = max(2, round(positive_float(periods, "periods") * steps_per_period) + 1)
    times = _steps(periods / frequency, count)
    motion = ObstacleMotion(
        obstacle=0,
        direction=normal,
        amplitude=nonnegative_float(amplitude, "amplitude"),
        frequency=frequency,
        origin=wall.point,
    )
    return _checked(
        Scenario(
            name="moving_wall",
            description="the bent tip on a wall moving sinusoidally along its normal",
            catheter=catheter,
            environment=Environment([wall]),
            times=times,
            tensions=Schedule.constant(pulled[0]),
            insertion=Schedule.constant(0.0),
            roll=Schedule.constant(0.0),
            motions=(motion,),
            n_links=n_links,
        )
    )


def arch_centerline(
    bend_radius: float, straight: float, arch_angle: float = np.pi, n_arch: int = 25
) -> np.ndarray:
    """Centreline of an aortic-arch-like vessel, (K, 3) [m].

    From 5 mm below the introducer's exit straight up the +z axis to ``straight``, then a
    circular arc of ``bend_radius`` in the x-z plane bending toward +x through ``arch_angle``,
    then straight on for 30 mm.

    Args:
        bend_radius: Radius of the bend [m], > 0.
        straight: Height of the start of the bend above the exit [m], > 0.
        arch_angle: Angle of the bend [rad], in (0, pi].
        n_arch: Points on the arc.
    """
    rho = positive_float(bend_radius, "bend_radius")
    height = positive_float(straight, "straight")
    angle = positive_float(arch_angle, "arch_angle")
    if angle > np.pi:
        raise ParameterError(f"arch_angle: must lie in (0, pi] rad, got {angle!r}")
    start = np.column_stack([np.zeros(5), np.zeros(5), np.linspace(-5e-3, height, 6)[:-1]])
    phi = np.linspace(0.0, angle, n_arch)
    arc = np.column_stack([rho * (1 - np.cos(phi)), np.zeros_like(phi), height + rho * np.sin(phi)])
    tangent = np.array([np.sin(angle), 0.0, np.cos(angle)])
    tail = arc[-1] + np.linspace(0.0, 30e-3, 6)[1:, None] * tangent
    return np.concatenate([start, arc, tail])


def vessel_insertion(
    catheter: Catheter | None = None,
    *,
    bend_radius: float = 12e-3,
    clearance: float = 2.5e-3,
    straight: float = 20e-3,
    friction_coefficient: float = 0.1,
    start_free_length: float = 15e-3,
    final_insertion: float = 5e-3,
    steering: float = 0.5,
    tendon: int = 0,
    speed: float = 10e-3,
    steps: int = 24,
    n_links: int = 50,
) -> Scenario:
    r"""Insertion through an aortic-arch-like vessel, steered by a tendon, with body contacts.

    The vessel (:func:`arch_centerline`) has a lumen ``clearance`` wider than the catheter's
    outer radius; the catheter starts straight in its straight part with ``start_free_length``
    out of the introducer and is pushed at ``speed`` until ``final_insertion``, past the bend.
    As the tip enters the bend, the tendon is pulled toward the bend, up to ``steering`` times
    the tension whose constant curvature matches the bend, :math:`T = s\, EI / (\rho\, r_t)`,
    reached after a third of the arc (a pure tendon moment bends the whole free length, so full
    steering would press the straight part on the wall). The tip is pushed along the outer wall
    and the body rests on the inner one.

    The default catheter is Back et al.'s (EI = 6.4e-5 N*m^2, 4 mm): Yaftian's is 11 times
    stiffer, and its tendons cannot bend it to a 12 mm radius.

    Args:
        catheter: The catheter; ``None`` for :func:`models.presets.back2016`.
        bend_radius: Radius of the vessel's bend [m] (10-15 mm for the arch scaled down).
        clearance: Lumen radius minus the catheter's outer radius [m], > 0.
        straight: Straight length of the vessel from the exit to the bend [m], above
            ``start_free_length``.
        friction_coefficient: Coulomb friction of the vessel wall [-], >= 0.
        start_free_length: Length out of the introducer at the start [m], > 0.
        final_insertion: Insertion at the end [m] (free length = length + insertion).
        steering: Share of the bend-matching tension applied in the bend [-], >= 0.
        tendon: Index of the tendon pulled toward the bend (it must lie at angle 0, +x).
        speed: Insertion speed [m/s], > 0.
        steps: Number of steps, >= 2.
        n_links: Links over the catheter's nominal length.

    Returns:
        The scenario; the vessel is ``environment.obstacles[0]``.

    Raises:
        ParameterError: If an argument is out of range or the straight start touches the
            vessel.
    """
    from . import presets

    catheter = _catheter(catheter, presets.back2016)
    radius = 0.5 * catheter.outer_diameter
    start = positive_float(start_free_length, "start_free_length")
    height = positive_float(straight, "straight")
    if start >= height:
        raise ParameterError(
            f"start_free_length: must be below straight ({height:g} m, where the bend starts), "
            f"got {start!r}"
        )
    rho = positive_float(bend_radius, "bend_radius")
    vessel = Vessel(
        arch_centerline(rho, height),
        radius + positive_float(clearance, "clearance"),
        friction_coefficient=nonnegative_float(friction_coefficient, "friction_coefficient"),
    )
    low = start - catheter.length
    high = finite_float(final_insertion, "final_insertion")
    if high <= low:
        raise ParameterError(
            f"final_insertion: must exceed the start's {low:g} m (free length "
            f"{start:g} m), got {high!r}"
        )
    times = _steps((high - low) / positive_float(speed, "speed"), steps)
    insertion = low + (high - low) * times / times[-1]
    share = np.clip(3.0 * (catheter.length + insertion - height) / (np.pi * rho), 0.0, 1.0)
    tensions = _tendon_tensions(catheter, tendon, share)  # the tendon index checked here
    matching = catheter.sections[-1].bending_stiffness / (rho * catheter.tendons[tendon].offset)
    tensions *= nonnegative_float(steering, "steering") * matching
    return _checked(
        Scenario(
            name="vessel_insertion",
            description="insertion through an aortic-arch-like vessel, steered by a tendon",
            catheter=catheter,
            environment=Environment([vessel]),
            times=times,
            tensions=Schedule(times, tensions),
            insertion=Schedule(times, insertion),
            roll=Schedule.constant(0.0),
            n_links=n_links,
            insertion_range=(low, high),
        )
    )


def atrium(
    catheter: Catheter | None = None,
    *,
    radius: float = 20e-3,
    entry_depth: float = 8e-3,
    friction_coefficient: float = 0.0,
    start_free_length: float = 15e-3,
    final_insertion: float = 0.0,
    max_tension: float = 0.8,
    tendon: int = 0,
    duration: float = 4.0,
    steps: int = 41,
    n_links: int = 50,
) -> Scenario:
    """A catheter inserted into a sphere seen from inside (an atrium) and bent onto its wall.

    The introducer's exit (the transseptal puncture) lies ``entry_depth`` inside the sphere,
    whose centre is on the +z axis; the catheter is pushed from ``start_free_length`` to
    ``final_insertion`` while its tendon tension ramps to ``max_tension`` over the first half,
    so the tip sweeps onto the wall and then slides along it. The wall is frictionless by
    default; with friction up to 0.1 the run converges too, with 0.2 one of its steps is
    reported unstable (the stability test counts a sliding contact as holding the catheter
    only along the wall's normal); steps of 1 mm of insertion keep each step's change of
    contact small.

    Args:
        catheter: The catheter; ``None`` for :func:`models.presets.back2016`.
        radius: Radius of the sphere [m], > 0.
        entry_depth: Distance of the exit from the sphere's wall, inward [m], in (0, radius);
            more than the catheter's outer radius.
        friction_coefficient: Coulomb friction of the wall [-], >= 0.
        start_free_length: Length out of the introducer at the start [m], > 0.
        final_insertion: Insertion at the end [m].
        max_tension: Largest tension of the pulled tendon [N], >= 0.
        tendon: Index of the pulled tendon.
        duration: Duration [s], > 0.
        steps: Number of steps, >= 2.
        n_links: Links over the catheter's nominal length.

    Returns:
        The scenario; the sphere is ``environment.obstacles[0]``.

    Raises:
        ParameterError: If an argument is out of range or the straight start touches the
            wall.
    """
    from . import presets

    catheter = _catheter(catheter, presets.back2016)
    big = positive_float(radius, "radius")
    depth = positive_float(entry_depth, "entry_depth")
    if depth >= big:
        raise ParameterError(f"entry_depth: must be below the radius {big:g} m, got {depth!r}")
    sphere = Sphere(
        [0.0, 0.0, big - depth],
        big,
        inside=True,
        friction_coefficient=nonnegative_float(friction_coefficient, "friction_coefficient"),
    )
    low = positive_float(start_free_length, "start_free_length") - catheter.length
    high = finite_float(final_insertion, "final_insertion")
    if high < low:
        raise ParameterError(f"final_insertion: must be >= the start's {low:g} m, got {high!r}")
    times = _steps(duration, steps)
    share = times / times[-1]
    pull = nonnegative_float(max_tension, "max_tension") * np.minimum(1.0, 2.0 * share)
    return _checked(
        Scenario(
            name="atrium",
            description="a catheter inserted and bent onto the wall of a sphere seen from inside",
            catheter=catheter,
            environment=Environment([sphere]),
            times=times,
            tensions=Schedule(times, _tendon_tensions(catheter, tendon, pull)),
            insertion=Schedule(times, low + (high - low) * share),
            roll=Schedule.constant(0.0),
            n_links=n_links,
            insertion_range=(low, high),
        )
    )


def _tilt(value: object) -> float:
    tilt = finite_float(value, "tilt")
    if not 0.0 <= tilt < 0.5 * np.pi:
        raise ParameterError(f"tilt: must lie in [0, pi/2) rad, got {tilt!r}")
    return tilt
