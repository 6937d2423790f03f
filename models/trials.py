"""Calibration trials in HDF5: the documented file format, its reader, its writers.

A trials file holds the bench data that :mod:`models.calibration` identifies parameters from,
next to the nominal catheter as YAML text: load-deflection trials (``load_deflection/``), a
motor against a load cell (``motor/``), tensions on both ends of a tendon while pulling and
releasing (``friction/``), and points seen by a tracker and known in the base frame
(``registration/``). Each group is optional; ``docs/trials.md`` describes them field by field.

Reading validates everything on opening with the helpers of :mod:`models.recording` (shapes,
NaN, units, the catheter through the safe YAML loader) and executes nothing from the file.
:func:`calibrate` runs every calibration the file has.

Example:
    >>> import numpy as np
    >>> from models import presets, trials
    >>> path = trials.simulate_trials(
    ...     "bench.h5", presets.yaftian(), rng=np.random.default_rng(0)
    ... )  # doctest: +SKIP
    >>> result = trials.calibrate(trials.read_trials(path))  # doctest: +SKIP
    >>> result.stiffness.catheter.to_yaml("my_catheter.yaml")  # doctest: +SKIP
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from .calibration import (
    FrictionEstimate,
    LoadDeflectionTrial,
    MotorConstantEstimate,
    StiffnessEstimate,
    TrackerRegistration,
    fit_channel_friction,
    fit_motor_constant,
    fit_section_stiffness,
    register_tracker,
    wrap_angle,
)
from .catheter import Catheter
from .exceptions import ParameterError
from .loads import PointLoad
from .recording import _catheter_yaml, _h5py, _HDF5Reader, _text

__all__ = [
    "FORMAT",
    "GROUPS",
    "VERSION",
    "Calibration",
    "FrictionTrial",
    "MotorTrial",
    "RegistrationTrial",
    "Trials",
    "TrialsError",
    "calibrate",
    "read_trials",
    "simulate_trials",
    "write_trials",
]

#: Value of the root attribute ``format``.
FORMAT = "catheter-trials"
#: Version of the layout this module reads and writes.
VERSION = 1
#: The calibration groups, each optional (at least one present).
GROUPS = ("load_deflection", "motor", "friction", "registration")


class TrialsError(ParameterError):
    """A trials file is missing, not HDF5, or breaks the layout (names the file and dataset)."""


@dataclass(frozen=True, eq=False)
class MotorTrial:
    """Motor current against a load cell on the tendon (``motor/``).

    Attributes:
        current: Motor currents, (F,) [A].
        tension: Tensions measured by the load cell, (F,) [N].
        pulley_diameter: Diameter of the pulley on the motor shaft [m].
        tension_std: Noise of the load cell [N]; ``None`` when unknown.
    """

    current: np.ndarray
    tension: np.ndarray
    pulley_diameter: float
    tension_std: float | None = None


@dataclass(frozen=True, eq=False)
class FrictionTrial:
    """Tensions at both ends of a tendon while pulling and releasing (``friction/``).

    Attributes:
        proximal_tension: Tension at the motor, (F,) [N].
        distal_tension: Tension at the anchor, (F,) [N].
        pulling: True while pulling, False while releasing, (F,).
        wrap_angles: Wrap angle of the channel at each sample, (F,) [rad].
        fit_gain: Also fit a log gain between the two load cells.
    """

    proximal_tension: np.ndarray
    distal_tension: np.ndarray
    pulling: np.ndarray
    wrap_angles: np.ndarray
    fit_gain: bool = False


@dataclass(frozen=True, eq=False)
class RegistrationTrial:
    """Points seen by the tracker and the same points in the base frame (``registration/``).

    Attributes:
        position_in_tracker: Points in the tracker frame, (N, 3) [m].
        position_in_base: The same points in the base frame, (N, 3) [m].
        position_std: Noise of each coordinate [m]; ``None`` when unknown.
    """

    position_in_tracker: np.ndarray
    position_in_base: np.ndarray
    position_std: float | None = None


@dataclass(frozen=True, eq=False)
class Trials:
    """The content of a trials file, in SI units; absent groups are ``None``.

    Attributes:
        catheter: The nominal catheter (its stiffnesses the initial guess of the fit).
        load_deflection: The load-deflection trials, in file order.
        gravity: Gravity in the base frame during those trials, (3,) [m/s^2], or ``None``.
        motor: The motor trial.
        friction: The friction trial.
        registration: The registration points.
    """

    catheter: Catheter
    load_deflection: tuple[LoadDeflectionTrial, ...] | None = None
    gravity: np.ndarray | None = None
    motor: MotorTrial | None = None
    friction: FrictionTrial | None = None
    registration: RegistrationTrial | None = None


# ---------------------------------------------------------------------------- reading
class _TrialsReader(_HDF5Reader):
    _error_type = TrialsError

    def __init__(self, path: str | os.PathLike) -> None:
        self._open(path)

    def close(self) -> None:
        self._file.close()

    def array(
        self, name: str, shape: tuple[int | None, ...], kind: str | None = None
    ) -> np.ndarray:
        item = self._dataset(name)
        self._shape(name, item, shape)
        values = self._read_all(name, item)
        bad = ~np.isfinite(values)
        if np.any(bad):
            where = tuple(int(i) for i in np.argwhere(bad)[0])
            raise self._error(f"{name}: NaN or infinite value at index {where}")
        return values * (self._scale(name, item, kind) if kind else 1.0)

    def std(self, name: str) -> float | None:
        item = self._file[name]
        return float(self._std(name, item, [], "std")) if "std" in item.attrs else None

    def group(self, name: str) -> Any:
        item = self._file[name]
        if not isinstance(item, _h5py().Group):
            raise self._error(f"{name}: expected a group, got a dataset")
        return item

    def attribute(self, where: str, key: str, shape: tuple[int, ...] = ()) -> np.ndarray:
        attrs = self._file[where].attrs
        if key not in attrs:
            raise self._error(f"{where}: missing attribute {key!r}")
        try:
            value = np.asarray(attrs[key], dtype=float)
        except (TypeError, ValueError):
            raise self._error(f"{where}.attrs[{key!r}]: expected numbers") from None
        if value.shape != shape or not np.all(np.isfinite(value)):
            raise self._error(f"{where}.attrs[{key!r}]: expected finite {shape}, got {value}")
        return value


def read_trials(path: str | os.PathLike) -> Trials:
    """Read and validate a trials file (loaded whole: bench trials are small).

    Raises:
        TrialsError: If the file is missing or not HDF5, an attribute or dataset is missing,
            has a wrong shape, NaN or unknown units, the catheter YAML does not validate, a
            trial does not fit the catheter, or the file has no calibration group.
    """
    reader = _TrialsReader(path)
    try:
        return _read(reader)
    finally:
        reader.close()


def _read(r: _TrialsReader) -> Trials:
    catheter = r._header(FORMAT, VERSION, "the nominal catheter")
    present = [name for name in GROUPS if name in r._file]
    if not present:
        raise r._error(f"no calibration group: expected at least one of {', '.join(GROUPS)}")
    trials = Trials(catheter)
    try:
        if "load_deflection" in present:
            gravity = None
            if "gravity" in r.group("load_deflection").attrs:
                gravity = r.attribute("load_deflection", "gravity", (3,))
            trials = replace(trials, load_deflection=_load_deflection(r, catheter), gravity=gravity)
        if "motor" in present:
            trials = replace(trials, motor=_motor(r))
        if "friction" in present:
            trials = replace(trials, friction=_friction(r))
        if "registration" in present:
            trials = replace(trials, registration=_registration(r))
    except TrialsError:
        raise
    except ParameterError as error:
        raise r._error(str(error)) from None
    return trials


def _load_deflection(r: _TrialsReader, catheter: Catheter) -> tuple[LoadDeflectionTrial, ...]:
    group = r.group("load_deflection")
    names = sorted(group)
    if not names:
        raise r._error("load_deflection/: no trial (expected subgroups, one per trial)")
    m, length = catheter.n_tendons, catheter.length
    out = []
    for name in names:
        g = f"load_deflection/{name}"
        r.group(g)
        tensions = r.array(f"{g}/tensions", (m,), "force")
        if np.any(tensions < 0.0):
            raise r._error(f"{g}/tensions: expected values >= 0 N (tendons only pull)")
        s = r.array(f"{g}/arc_lengths", (None,), "length")
        positions = r.array(f"{g}/positions", (len(s), 3), "length")
        loads = []
        if f"{g}/load_arc_lengths" in r._file or f"{g}/load_forces" in r._file:
            s_load = r.array(f"{g}/load_arc_lengths", (None,), "length")
            forces = r.array(f"{g}/load_forces", (len(s_load), 3), "force")
            moments = np.zeros_like(forces)
            if f"{g}/load_moments" in r._file:
                moments = r.array(f"{g}/load_moments", (len(s_load), 3))
            loads = [PointLoad(*args) for args in zip(s_load, forces, moments, strict=True)]
        for dataset, values in [
            ("arc_lengths", s),
            *([("load_arc_lengths", s_load)] if loads else []),
        ]:
            if np.any(values < 0.0) or np.any(values > length * (1.0 + 1e-9)):
                raise r._error(f"{g}/{dataset}: expected values in [0, {length:g}] m")
        out.append(LoadDeflectionTrial(tensions, loads, s, positions, r.std(f"{g}/positions")))
    return tuple(out)


def _motor(r: _TrialsReader) -> MotorTrial:
    r.group("motor")
    current = r.array("motor/current", (None,), "current")
    tension = r.array("motor/tension", (len(current),), "force")
    diameter = float(r.attribute("motor", "pulley_diameter"))
    if diameter <= 0.0:
        raise r._error(f"motor.attrs['pulley_diameter']: expected > 0 m, got {diameter:g}")
    return MotorTrial(current, tension, diameter, r.std("motor/tension"))


def _friction(r: _TrialsReader) -> FrictionTrial:
    group = r.group("friction")
    proximal = r.array("friction/proximal_tension", (None,), "force")
    n = len(proximal)
    distal = r.array("friction/distal_tension", (n,), "force")
    pulling = r.array("friction/pulling", (n,))
    if not np.all((pulling == 0.0) | (pulling == 1.0)):
        raise r._error("friction/pulling: expected 0 (releasing) or 1 (pulling)")
    if "wrap_angles" in group:
        wraps = r.array("friction/wrap_angles", (n,))
    elif "shapes" in group:
        shapes = r.array("friction/shapes", (n, None, 3), "length")
        ends = r.array("friction/end_tangents", (n, 3)) if "end_tangents" in group else None
        wraps = np.array(
            [
                wrap_angle(p, end_tangent=None if ends is None else ends[k])
                for k, p in enumerate(shapes)
            ]
        )
    else:
        raise r._error("friction/wrap_angles: missing (give it, or friction/shapes)")
    fit_gain = bool(_text(group.attrs.get("fit_gain", False)))
    return FrictionTrial(proximal, distal, pulling.astype(bool), wraps, fit_gain)


def _registration(r: _TrialsReader) -> RegistrationTrial:
    r.group("registration")
    tracker = r.array("registration/position_in_tracker", (None, 3), "length")
    base = r.array("registration/position_in_base", (len(tracker), 3), "length")
    return RegistrationTrial(tracker, base, r.std("registration/position_in_tracker"))


# ---------------------------------------------------------------------------- writing
def write_trials(  # noqa: PLR0913
    path: str | os.PathLike,
    catheter: Catheter,
    *,
    load_deflection: Sequence[LoadDeflectionTrial] | None = None,
    gravity: Sequence[float] | np.ndarray | None = None,
    motor: MotorTrial | None = None,
    friction: FrictionTrial | None = None,
    registration: RegistrationTrial | None = None,
) -> Path:
    """Write a trials file (SI units; replaced if it exists); give at least one group.

    Args:
        path: The file to write.
        catheter: The nominal catheter, written as YAML text in the ``catheter`` attribute.
        load_deflection: Load-deflection trials (``load_deflection/trial_000``, ...).
        gravity: Gravity in the base frame during them [m/s^2], or ``None``.
        motor: A motor against a load cell.
        friction: Tensions at both ends of a tendon.
        registration: Tracker points and their base-frame counterparts.

    Returns:
        The path written.

    Raises:
        TrialsError: If no group is given or the catheter is not a :class:`models.Catheter`.
    """
    if not isinstance(catheter, Catheter):
        raise TrialsError(f"catheter: expected a models.Catheter, got {type(catheter).__name__}")
    if load_deflection is None and motor is None and friction is None and registration is None:
        raise TrialsError("write_trials: give at least one of the calibration groups")
    h5py = _h5py()
    with h5py.File(Path(path), "w") as file:
        file.attrs["format"] = FORMAT
        file.attrs["version"] = VERSION
        file.attrs["catheter"] = _catheter_yaml(catheter)

        def put(name: str, values: Any, units: str | None = None, std: float | None = None) -> None:
            item = file.create_dataset(name, data=np.asarray(values, dtype=float))
            if units is not None:
                item.attrs["units"] = units
            if std is not None:
                item.attrs["std"] = float(std)

        if load_deflection is not None:
            group = file.create_group("load_deflection")
            if gravity is not None:
                group.attrs["gravity"] = np.asarray(gravity, dtype=float)
            for k, trial in enumerate(load_deflection):
                g = f"load_deflection/trial_{k:03d}"
                put(f"{g}/tensions", trial.tensions, "N")
                put(f"{g}/arc_lengths", trial.arc_lengths, "m")
                put(f"{g}/positions", trial.positions, "m", trial.position_std)
                loads = tuple(trial.loads)  # type: ignore[arg-type]  # a tuple after __post_init__
                if loads:
                    put(f"{g}/load_arc_lengths", [load.arc_length for load in loads], "m")
                    put(f"{g}/load_forces", [load.force for load in loads], "N")
                    put(f"{g}/load_moments", [load.moment for load in loads])
        if motor is not None:
            put("motor/current", motor.current, "A")
            put("motor/tension", motor.tension, "N", motor.tension_std)
            file["motor"].attrs["pulley_diameter"] = float(motor.pulley_diameter)
        if friction is not None:
            put("friction/proximal_tension", friction.proximal_tension, "N")
            put("friction/distal_tension", friction.distal_tension, "N")
            put("friction/pulling", np.asarray(friction.pulling, dtype=float))
            put("friction/wrap_angles", friction.wrap_angles)
            file["friction"].attrs["fit_gain"] = bool(friction.fit_gain)
        if registration is not None:
            put(
                "registration/position_in_tracker",
                registration.position_in_tracker,
                "m",
                registration.position_std,
            )
            put("registration/position_in_base", registration.position_in_base, "m")
    return Path(path)


# ---------------------------------------------------------------------------- calibrating
@dataclass(frozen=True, eq=False)
class Calibration:
    """What :func:`calibrate` identified; a field is ``None`` when its group was absent.

    Attributes:
        catheter: The calibrated catheter (the nominal one with the fitted stiffnesses, or the
            nominal one when there were no load-deflection trials).
        stiffness: The section stiffnesses.
        motor: The motor constant.
        friction: The channel friction coefficient.
        registration: The tracker-to-base transform.
    """

    catheter: Catheter
    stiffness: StiffnessEstimate | None = None
    motor: MotorConstantEstimate | None = None
    friction: FrictionEstimate | None = None
    registration: TrackerRegistration | None = None


def calibrate(
    trials: Trials, *, n_links: int = 30, fit_torsion: bool = False, fit_friction: bool = False
) -> Calibration:
    """Run every calibration whose group the trials have (:mod:`models.calibration`).

    Args:
        trials: What :func:`read_trials` returned.
        n_links: Links of the chain of the stiffness fit.
        fit_torsion: Also fit the torsional stiffness of each section.
        fit_friction: Also fit the tendon channels' friction coefficient with the stiffness,
            from the load-deflection trials that pull tendons (the catheter gets it).

    Raises:
        ParameterError: If the data do not identify a parameter (from :mod:`models.calibration`).
        ConvergenceError: If the statics of a trial fails at the nominal stiffnesses.
    """
    out = Calibration(trials.catheter)
    if trials.load_deflection is not None:
        stiffness = fit_section_stiffness(
            trials.catheter,
            trials.load_deflection,
            n_links=n_links,
            fit_torsion=fit_torsion,
            fit_friction=fit_friction,
            gravity=trials.gravity,
        )
        out = replace(out, catheter=stiffness.catheter, stiffness=stiffness)
    if trials.motor is not None:
        m = trials.motor
        motor = fit_motor_constant(
            m.current, m.tension, m.pulley_diameter, tension_std=m.tension_std
        )
        out = replace(out, motor=motor)
    if trials.friction is not None:
        f = trials.friction
        friction = fit_channel_friction(
            f.proximal_tension, f.distal_tension, f.pulling, f.wrap_angles, fit_gain=f.fit_gain
        )
        out = replace(out, friction=friction)
    if trials.registration is not None:
        g = trials.registration
        registration = register_tracker(
            g.position_in_tracker, g.position_in_base, position_std=g.position_std
        )
        out = replace(out, registration=registration)
    return out


# ---------------------------------------------------------------------------- simulating
def simulate_trials(  # noqa: PLR0913
    path: str | os.PathLike,
    catheter: Catheter,
    *,
    rng: np.random.Generator,
    nominal: Catheter | None = None,
    n_links: int = 60,
    n_points: int = 20,
    position_std: float = 3e-5,
    motor_constant: float = 0.05,
    friction_coefficient: float = 0.1,
    tension_relative_std: float = 0.01,
) -> Path:
    """Simulate bench trials of ``catheter`` (the truth) and write them as a trials file.

    Load-deflection: a tip force and a mid-length force in four directions 45 degrees apart,
    and each tendon pulled alone, sized to bend the softest section by about 0.5 rad; positions of
    ``n_points`` tracked points from the statics of a ``n_links`` chain, read with
    :func:`models.sensors.read_positions`. Motor: 20 currents on a 20 mm pulley, 5 mN
    load-cell noise. Friction: the capstan law on the wrap angles of three shapes bent by the
    first tendon (about 0.5, 1 and 1.5 rad), pulling and releasing. Registration: eight points
    of two bent shapes seen by a tracker rotated by 0.37 rad and shifted by 0.11 m, with
    ``position_std`` noise.

    Args:
        path: The file to write.
        catheter: The true catheter.
        rng: Random generator of the noise.
        nominal: The catheter written in the file (the fit's initial guess); default: the
            true one with every stiffness 1.3 times larger.
        n_links: Links of the chain that generates the data (finer than the fit's).
        n_points: Tracked points per trial, evenly spaced up to the tip.
        position_std: Tracker noise [m].
        motor_constant: True K_m [N*m/A].
        friction_coefficient: True channel friction coefficient [-].
        tension_relative_std: Relative noise of the friction trial's load cells [-].

    Returns:
        The path written.
    """
    from .sensors import read_positions

    chain = catheter.discretize(n_links)
    length = catheter.length
    s = np.linspace(length / n_points, length, n_points)
    softest = min(section.bending_stiffness for section in catheter.sections)
    force = 0.5 * softest / length**2  # [N]: a tip force that bends by about 0.5 rad
    cases: list[tuple[np.ndarray, list[PointLoad]]] = []
    zero = np.zeros(catheter.n_tendons)
    for angle in np.arange(4) * np.pi / 4:
        f = force * np.array([np.cos(angle), np.sin(angle), 0.0])
        cases.append((zero, [PointLoad(length, f)]))
        cases.append((zero, [PointLoad(0.5 * length, -2.0 * f)]))
    for k, tendon in enumerate(catheter.tendons):
        tensions = zero.copy()
        tensions[k] = 0.5 * softest / (length * tendon.offset)  # [N]: about 0.5 rad of bending
        cases.append((tensions, []))
    load_deflection = []
    shapes = []
    for tensions, loads in cases:
        eq = chain.solve_statics(tensions, loads)
        shapes.append(eq)
        measured = read_positions(eq, s, position_std, rng)
        load_deflection.append(LoadDeflectionTrial(tensions, loads, s, measured, position_std))
    current = np.linspace(0.05, 1.0, 20)  # [A]
    diameter = 0.020  # [m]
    tension = 2.0 * motor_constant * current / diameter + rng.normal(scale=5e-3, size=20)
    wraps, proximal, distal, pulling = [], [], [], []
    for scale in (1.0, 2.0, 3.0):  # the first tendon pulled to about 0.5, 1 and 1.5 rad
        eq = chain.solve_statics(scale * cases[-len(catheter.tendons)][0], [])
        theta = wrap_angle(
            eq.positions(np.linspace(0.0, length, 12)), end_tangent=eq.tangents([length])[0]
        )
        for direction in (True, False):
            for t in np.linspace(0.2, 1.5, 8):
                noise = 1.0 + rng.normal(scale=tension_relative_std, size=2)
                sign = 1.0 if direction else -1.0
                proximal.append(t * noise[0])
                distal.append(t * math.exp(-sign * friction_coefficient * theta) * noise[1])
                pulling.append(direction)
                wraps.append(theta)
    points_in_base = np.concatenate([eq.positions(s[3::5]) for eq in shapes[:2]])
    from scipy.spatial.transform import Rotation

    rotation = Rotation.from_rotvec([0.3, -0.2, 0.1]).as_matrix()
    translation = np.array([0.1, -0.05, 0.02])
    # tracker = R^T (base - t), so that base = R tracker + t
    tracker = (points_in_base - translation) @ rotation
    tracker = tracker + rng.normal(scale=position_std, size=tracker.shape)
    if nominal is None:
        sections = tuple(
            replace(
                sec,
                bending_stiffness=1.3 * sec.bending_stiffness,
                torsional_stiffness=1.3 * sec.torsional_stiffness,
            )
            for sec in catheter.sections
        )
        nominal = replace(catheter, sections=sections)
    return write_trials(
        path,
        nominal,
        load_deflection=load_deflection,
        motor=MotorTrial(current, tension, diameter, 5e-3),
        friction=FrictionTrial(
            np.array(proximal), np.array(distal), np.array(pulling), np.array(wraps)
        ),
        registration=RegistrationTrial(tracker, points_in_base, position_std),
    )
