r"""Calibration of a catheter model from bench data, each estimate with its standard deviation.

Four identifications, each a function returning a typed result:

- :func:`fit_section_stiffness`: bending (and optionally torsional) stiffness of every section
  from load-deflection trials, and optionally one friction coefficient of the tendon channels
  from trials that pull the tendons. Khan et al. identify one joint stiffness from planar
  trials by a pseudo-inverse of joint angles against joint torques (Khan et al., Eq. 6); here
  the unknowns are the stiffnesses of the physical sections (and the friction), and the model
  is the library's own large-deflection statics, fitted to the measured positions of tracked
  points by nonlinear least squares.
- :func:`fit_motor_constant`: the motor constant :math:`K_m` from the motor current against a
  load cell, :math:`T = 2 K_m I / D_p` (Yaftian, thesis, Eq. 27).
- :func:`fit_channel_friction`: the tendon-channel friction coefficient from the hysteresis of
  the tension ratio between pulling and releasing (capstan law).
- :func:`register_tracker`: the rigid transform from the tracker frame to the catheter base frame
  (Kabsch 1976; Umeyama 1991).

Uncertainty. Every least-squares estimate reports the linearized covariance
:math:`\hat\sigma^2 (J^T J)^{-1}` at the solution, with :math:`J` the Jacobian of the whitened
residuals; :math:`\hat\sigma^2 = 1` when the noise level is given, and the residual variance
:math:`\|r\|^2 / (n - p)` when it is not.

References:
    - Khan, Denasi, Kroese, Misra et al., "Reconstructing endovascular catheter interaction
      forces in 3D using multicore optical shape sensors", Sec. II-E, Eq. 6.
    - Yaftian, "Image-based and learning-based tip force estimation for tendon-driven
      catheters", thesis, Sec. 3.5.1, Eq. 27.
    - Kato, Okumura, Song, Golby, Hata, "Tendon-driven continuum robot for endoscopic surgery:
      preclinical development and validation of a tension propagation model", IEEE/ASME
      Trans. Mechatronics 20(5), 2015 (capstan friction, opposite when pulling and releasing).
    - Back et al., IROS 2016, Eq. 11-12 (capstan friction along a tendon being pulled).
    - W. Kabsch, "A solution for the best rotation to relate two sets of vectors", Acta Cryst.
      A32, 922-923, 1976.
    - S. Umeyama, "Least-squares estimation of transformation parameters between two point
      patterns", IEEE Trans. PAMI 13(4), 376-380, 1991.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from ._validation import brief, finite_array, positive_float
from .catheter import Catheter
from .chain import PRBChain
from .exceptions import ConvergenceError, ParameterError
from .loads import PointLoad, check_loads

__all__ = [
    "FrictionEstimate",
    "LoadDeflectionTrial",
    "MotorConstantEstimate",
    "StiffnessEstimate",
    "TrackerRegistration",
    "fit_channel_friction",
    "fit_motor_constant",
    "fit_section_stiffness",
    "register_tracker",
    "wrap_angle",
]

#: Relative singular value of the whitened Jacobian below which a parameter counts as not
#: identified by the data [-]: double precision leaves about 1e-8 of relative accuracy to a
#: finite-difference Jacobian, so anything smaller is noise, not information.
_IDENTIFIABLE = 1e-6
#: Step of the finite-difference Jacobian in log-stiffness [-]: a relative stiffness change of
#: 1e-5 moves the positions by about 1e-5 of the deflection, far above the 1e-10 relative
#: tolerance of the statics, and its truncation error (1e-10 relative) is far below the noise.
_DIFF_STEP = 1e-5
#: Smallest initial guess of the channel friction coefficient [-]: PTFE-lined channels are
#: about 0.05-0.2 (Kato et al. 2015).
_FRICTION_START = 0.05


@dataclass(frozen=True, eq=False)
class LoadDeflectionTrial:
    """One load-deflection trial: known loads and tensions, measured positions of tracked points.

    Attributes:
        tensions: Proximal tendon tensions, one per tendon [N] (``()`` for a passive catheter).
        loads: The known external loads (a weight, a load cell pushing on the tip or body).
        arc_lengths: Arc lengths of the tracked points, (N,) [m].
        positions: Their measured positions in the base frame, (N, 3) [m].
        position_std: Noise of each measured coordinate [m]; ``None`` when unknown (then the
            fit scales the covariance by the residual variance).
    """

    tensions: Sequence[float] | np.ndarray
    loads: Sequence[PointLoad] | PointLoad
    arc_lengths: Sequence[float] | np.ndarray
    positions: Sequence[Sequence[float]] | np.ndarray
    position_std: float | None = None

    def __post_init__(self) -> None:
        s = finite_array(self.arc_lengths, "arc_lengths", [None])
        if s.size == 0:
            raise ParameterError("arc_lengths: at least one tracked point is needed, got none")
        positions = finite_array(self.positions, "positions", [len(s), 3])
        object.__setattr__(self, "arc_lengths", s)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "tensions", finite_array(self.tensions, "tensions", [None]))
        loads = (self.loads,) if isinstance(self.loads, PointLoad) else self.loads
        if isinstance(loads, str | bytes) or not isinstance(loads, Sequence):
            raise ParameterError(f"loads: expected a sequence of PointLoad, got {brief(loads)}")
        object.__setattr__(self, "loads", tuple(loads))
        if self.position_std is not None:
            std = positive_float(self.position_std, "position_std")
            if not math.isfinite(std):
                raise ParameterError(f"position_std: must be finite, got {std}")
            object.__setattr__(self, "position_std", std)


@dataclass(frozen=True, eq=False)
class StiffnessEstimate:
    """Section stiffnesses identified from load-deflection trials.

    Attributes:
        bending_stiffness: EI of each section, (n_sections,) [N*m^2].
        bending_stiffness_std: Its standard deviation, (n_sections,) [N*m^2].
        torsional_stiffness: GJ of each section, (n_sections,) [N*m^2] (the prior values
            when torsion was not fitted).
        torsional_stiffness_std: Its standard deviation [N*m^2]; ``None`` when not fitted.
        covariance: Covariance of the fitted parameters (EI of each section, then GJ of each
            section when fitted, then the channel friction when fitted) [N^2*m^4, and N*m^2
            and [-] for the friction's rows].
        catheter: The catheter with the fitted stiffnesses (and channel friction).
        residual_rms: RMS of the whitened residuals at the solution [-] (about 1 when the
            given noise level is right; [m] when it was not given).
        success: Whether the least-squares solver reported convergence.
        message: The solver's message.
    """

    bending_stiffness: np.ndarray
    bending_stiffness_std: np.ndarray
    torsional_stiffness: np.ndarray
    torsional_stiffness_std: np.ndarray | None
    covariance: np.ndarray
    catheter: Catheter
    residual_rms: float
    success: bool
    message: str
    #: The tendon channels' friction coefficient, one for every tendon [-]; ``None`` when not
    #: fitted (the catheter keeps its own).
    channel_friction: float | None = None
    #: Its standard deviation [-]; ``None`` when not fitted.
    channel_friction_std: float | None = None


def _with_stiffness(
    catheter: Catheter, ei: np.ndarray, gj: np.ndarray, friction: float | None = None
) -> Catheter:
    sections = tuple(
        replace(section, bending_stiffness=float(b), torsional_stiffness=float(t))
        for section, b, t in zip(catheter.sections, ei, gj, strict=True)
    )
    tendons = catheter.tendons
    if friction is not None:
        tendons = tuple(replace(t, friction_coefficient=friction) for t in tendons)
    return replace(catheter, sections=sections, tendons=tendons)


def _check_trials(chain: PRBChain, trials: object) -> tuple[LoadDeflectionTrial, ...]:
    if isinstance(trials, LoadDeflectionTrial):
        trials = (trials,)
    if not isinstance(trials, Sequence) or isinstance(trials, str | bytes):
        raise ParameterError(
            f"trials: expected a sequence of LoadDeflectionTrial, got {brief(trials)}"
        )
    checked = tuple(trials)
    if not checked:
        raise ParameterError("trials: at least one trial is needed, got none")
    for i, trial in enumerate(checked):
        if not isinstance(trial, LoadDeflectionTrial):
            raise ParameterError(f"trials[{i}]: expected a LoadDeflectionTrial, got {brief(trial)}")
        try:
            chain.check_tensions(trial.tensions)
            check_loads(chain, trial.loads)
            chain.check_arc_lengths(trial.arc_lengths)
        except ParameterError as error:
            raise ParameterError(f"trials[{i}].{error}") from None
    known = [trial.position_std is not None for trial in checked]
    if any(known) and not all(known):
        raise ParameterError(
            "trials[].position_std: give it for every trial or for none, got it for "
            f"{sum(known)} of {len(known)}"
        )
    return checked


def fit_section_stiffness(  # noqa: PLR0913
    catheter: Catheter,
    trials: Sequence[LoadDeflectionTrial] | LoadDeflectionTrial,
    *,
    n_links: int = 30,
    fit_torsion: bool = False,
    fit_friction: bool = False,
    gravity: Sequence[float] | np.ndarray | None = None,
    max_evaluations: int = 200,
) -> StiffnessEstimate:
    r"""Identify the bending (and torsional) stiffness of each section from trials.

    Minimizes :math:`\sum_{trials} \sum_i \|p_i(\theta) - y_i\|^2 / \sigma^2` over
    :math:`\theta = \log(EI_k / EI_k^0)` (and :math:`\log GJ`, and the channel friction
    coefficient :math:`\mu \ge 0`), with :math:`p_i` the positions of the equilibrium of the
    chain of ``n_links`` links (:mod:`models.statics`), by ``scipy.optimize.least_squares``.
    The stiffnesses (and the tendons' mean friction coefficient, at least 0.05) of
    ``catheter`` are the initial guess; the other fields (lengths, tendon routing) are taken as
    known.

    The channel friction (``fit_friction``) is one coefficient shared by every tendon: the
    capstan law of :mod:`models.tendons` lowers a pulled tendon's tension along its bend, so
    a catheter bent by its tendons bends less near the tip than the same tensions without
    friction would; the tip loads with the tendons slack see the stiffness alone. Trials of
    both kinds separate the two: four weights and each tendon pulled to about 0.4 and 0.8
    rad of bend, 16 tracked points with 0.1 mm noise, give the coefficient of a 56 mm
    four-tendon catheter with a standard deviation of 0.014.

    Args:
        catheter: The catheter, its stiffnesses the initial guess [N*m^2].
        trials: The trials (at least as many measured coordinates as parameters, and loads
            that bend every section).
        n_links: Links of the model's chain.
        fit_torsion: Also fit GJ of each section (needs trials that twist the catheter).
        fit_friction: Also fit the tendon channels' friction coefficient (needs trials that
            bend the catheter with its tendons).
        gravity: Gravity in the base frame during the trials [m/s^2], or ``None``.
        max_evaluations: Largest number of residual evaluations.

    Returns:
        The estimate; check ``success``.

    Raises:
        ParameterError: On invalid inputs, or if the trials do not identify a parameter (the
            message names the section, or the friction).
        ConvergenceError: If the statics of a trial fails at the initial guess.
    """
    from scipy.optimize import least_squares

    if not isinstance(catheter, Catheter):
        raise ParameterError(f"catheter: expected a Catheter, got {brief(catheter)}")
    if fit_friction and not catheter.tendons:
        raise ParameterError("fit_friction: the catheter has no tendons, so no channel friction")
    checked = _check_trials(catheter.discretize(n_links, fit_torsion), trials)
    n_sections = len(catheter.sections)
    ei0 = np.array([section.bending_stiffness for section in catheter.sections])
    gj0 = np.array([section.torsional_stiffness for section in catheter.sections])
    names = [f"sections[{k}].bending_stiffness" for k in range(n_sections)]
    if fit_torsion:
        names += [f"sections[{k}].torsional_stiffness" for k in range(n_sections)]
    n_stiffness = len(names)
    if fit_friction:
        names.append("tendons[].friction_coefficient (the channel friction)")
    n_params = len(names)
    n_residuals = sum(3 * len(trial.arc_lengths) for trial in checked)
    known_noise = checked[0].position_std is not None
    if n_residuals < n_params + (0 if known_noise else 1):
        raise ParameterError(
            f"trials: {n_residuals} measured coordinates cannot identify {n_params} "
            "parameters (and the noise level, when not given); add trials or tracked points"
        )
    scale = np.array([trial.position_std or 1.0 for trial in checked])

    def stiffness(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ei = ei0 * np.exp(theta[:n_sections])
        gj = gj0 * np.exp(theta[n_sections:n_stiffness]) if fit_torsion else gj0
        return ei, gj

    def friction(theta: np.ndarray) -> float | None:
        return float(theta[n_stiffness]) if fit_friction else None

    def residuals(theta: np.ndarray) -> np.ndarray:
        model = _with_stiffness(catheter, *stiffness(theta), friction(theta))
        chain = model.discretize(n_links, fit_torsion)
        parts = []
        for trial, sigma in zip(checked, scale, strict=True):
            eq = chain.solve_statics(trial.tensions, trial.loads, gravity=gravity)
            parts.append(((eq.positions(trial.arc_lengths) - trial.positions) / sigma).ravel())
        return np.concatenate(parts)

    theta0 = np.zeros(n_params)
    lower = np.full(n_params, -np.inf)
    if fit_friction:
        # A start on the bound (no friction) stalls the bounded solver there whenever the
        # first step would lower the friction: start at least at a typical channel's.
        given = float(np.mean([t.friction_coefficient for t in catheter.tendons]))
        theta0[-1] = max(given, _FRICTION_START)
        lower[-1] = 0.0  # friction only holds a tendon back
    try:
        residuals(theta0)
    except ConvergenceError as error:
        raise ConvergenceError(
            f"fit_section_stiffness: the statics of a trial fails at the initial stiffnesses "
            f"({error}); start from closer values",
            residual=error.residual,
            iterations=error.iterations,
        ) from error
    solution = least_squares(
        residuals,
        theta0,
        method="trf",
        diff_step=_DIFF_STEP,
        max_nfev=max_evaluations,
        bounds=(lower, np.inf),
    )
    J = solution.jac
    _check_identified(J, names)
    dof = n_residuals - n_params
    variance = 1.0 if known_noise else 2.0 * float(solution.cost) / dof
    covariance_theta = variance * np.linalg.inv(J.T @ J)
    ei, gj = stiffness(solution.x)
    mu = friction(solution.x)
    values = np.concatenate([ei, gj]) if fit_torsion else ei
    # d(value)/d(theta) = value for the stiffnesses (log), 1 for the friction.
    factors = np.concatenate([values, [1.0]]) if fit_friction else values
    covariance = covariance_theta * np.outer(factors, factors)
    std = np.sqrt(np.diag(covariance))
    return StiffnessEstimate(
        bending_stiffness=ei,
        bending_stiffness_std=std[:n_sections],
        torsional_stiffness=gj,
        torsional_stiffness_std=std[n_sections:n_stiffness] if fit_torsion else None,
        covariance=covariance,
        catheter=_with_stiffness(catheter, ei, gj, mu),
        residual_rms=float(np.sqrt(2.0 * solution.cost / n_residuals)),
        success=bool(solution.success),
        message=str(solution.message),
        channel_friction=mu,
        channel_friction_std=float(std[-1]) if fit_friction else None,
    )


def _check_identified(J: np.ndarray, names: list[str]) -> None:
    """Refuse a fit whose Jacobian does not see every parameter (names the weakest)."""
    norms = np.linalg.norm(J, axis=0)
    largest = float(np.max(norms))
    for k, norm in enumerate(norms):
        if largest == 0.0 or norm <= _IDENTIFIABLE * largest:
            raise ParameterError(
                f"trials: too few or too weak trials to identify {names[k]} (the measured "
                "positions do not depend on it); add loads or tensions that deform it"
            )
    singular = np.linalg.svd(J / norms, compute_uv=False)
    if singular[-1] <= _IDENTIFIABLE * singular[0]:
        weakest = int(np.argmax(np.abs(np.linalg.svd(J / norms)[2][-1])))
        raise ParameterError(
            f"trials: too few trials to identify {names[weakest]} separately from the other "
            "parameters (their effects on the positions are proportional); add trials that "
            "load the sections differently"
        )


# ------------------------------------------------------------------------------ motor constant
@dataclass(frozen=True)
class MotorConstantEstimate:
    """Motor constant identified from current against a load cell (Yaftian, Eq. 27).

    Attributes:
        motor_constant: :math:`K_m` [N*m/A].
        motor_constant_std: Its standard deviation [N*m/A].
        offset: Tension at zero current (friction, load-cell bias) [N]; 0 when not fitted.
        offset_std: Its standard deviation [N]; 0 when not fitted.
        residual_std: Standard deviation of the tension residuals [N].
    """

    motor_constant: float
    motor_constant_std: float
    offset: float
    offset_std: float
    residual_std: float


def _paired(a: object, b: object, name_a: str, name_b: str) -> tuple[np.ndarray, np.ndarray]:
    x = finite_array(a, name_a, [None])
    y = finite_array(b, name_b, [len(x)])
    return x, y


def fit_motor_constant(
    current: Sequence[float] | np.ndarray,
    tension: Sequence[float] | np.ndarray,
    pulley_diameter: float,
    *,
    intercept: bool = True,
    tension_std: float | None = None,
) -> MotorConstantEstimate:
    r"""Fit :math:`T = 2 K_m I / D_p + T_0` by linear least squares (Yaftian, Eq. 27).

    Args:
        current: Motor currents, (F,) [A].
        tension: Tendon tensions measured by the load cell, (F,) [N].
        pulley_diameter: Diameter :math:`D_p` of the pulley on the motor shaft [m].
        intercept: Also fit the offset :math:`T_0` [N].
        tension_std: Noise of the load cell [N]; ``None``: estimated from the residuals.

    Raises:
        ParameterError: On mismatched or non-finite arrays, or too few distinct currents.
    """
    current, tension = _paired(current, tension, "current", "tension")
    diameter = positive_float(pulley_diameter, "pulley_diameter")
    columns = [2.0 * current / diameter]
    if intercept:
        columns.append(np.ones_like(current))
    A = np.stack(columns, axis=1)
    needed = A.shape[1] + (0 if tension_std is not None else 1)
    if len(current) < needed or np.ptp(current) == 0.0:
        raise ParameterError(
            f"current: at least {needed} samples at distinct currents are needed to identify "
            f"the motor constant, got {len(current)} (spread {np.ptp(current):g} A)"
        )
    x, variance, covariance = _linear_fit(A, tension, tension_std, "tension_std")
    return MotorConstantEstimate(
        motor_constant=float(x[0]),
        motor_constant_std=float(np.sqrt(covariance[0, 0])),
        offset=float(x[1]) if intercept else 0.0,
        offset_std=float(np.sqrt(covariance[1, 1])) if intercept else 0.0,
        residual_std=float(np.sqrt(variance)),
    )


def _linear_fit(
    A: np.ndarray, y: np.ndarray, std: float | None, std_name: str
) -> tuple[np.ndarray, float, np.ndarray]:
    """Least squares ``A x = y``: solution, noise variance used, covariance of ``x``."""
    x, *_ = np.linalg.lstsq(A, y, rcond=None)
    residual = y - A @ x
    if std is None:
        variance = float(residual @ residual) / (len(y) - A.shape[1])
    else:
        variance = positive_float(std, std_name) ** 2
    return x, variance, variance * np.linalg.inv(A.T @ A)


# ------------------------------------------------------------------------------ friction
@dataclass(frozen=True)
class FrictionEstimate:
    r"""Tendon-channel friction coefficient from the pulling/releasing hysteresis.

    Attributes:
        friction_coefficient: :math:`\mu` [-].
        friction_coefficient_std: Its standard deviation [-].
        log_gain: Fitted log ratio of the two tension sensors' gains [-]; 0 when not fitted.
        residual_std: Standard deviation of the log-ratio residuals [-].
    """

    friction_coefficient: float
    friction_coefficient_std: float
    log_gain: float
    residual_std: float


def wrap_angle(
    positions: Sequence[Sequence[float]] | np.ndarray,
    base_tangent: Sequence[float] | np.ndarray = (0.0, 0.0, 1.0),
    end_tangent: Sequence[float] | np.ndarray | None = None,
) -> float:
    """Total turning angle of a backbone given by ordered points [rad].

    The sum of the angles between consecutive directions: the base tangent, the chords between
    the points, and the end tangent when given (an EM sensor's axis at the anchor). This is
    the wrap angle of the capstan law for a tendon near the backbone (the turning of a tendon
    at offset r differs by the relative order r * curvature). Without ``end_tangent`` the
    chords miss half of the turning over the last one; noise adds to the sum, out of the plane
    of a bend always: space the points well beyond the noise (a chord of 5 mm with 0.02 mm
    noise turns by about 0.006 rad).

    Args:
        positions: Backbone points from the base (first) to the tendon's anchor (last), (N, 3)
            [m], N >= 2.
        base_tangent: Backbone direction at the base, (3,) [-] (+z of the base frame).
        end_tangent: Backbone direction at the last point, (3,) [-], or ``None``.

    Raises:
        ParameterError: On a wrong shape, non-finite entries, repeated points or zero tangents.
    """
    points = finite_array(positions, "positions", [None, 3])
    if len(points) < 2:
        raise ParameterError(f"positions: at least 2 points are needed, got {len(points)}")
    directions = [finite_array(base_tangent, "base_tangent", [3])]
    directions += list(np.diff(points, axis=0))
    if end_tangent is not None:
        directions.append(finite_array(end_tangent, "end_tangent", [3]))
    stacked = np.array(directions)
    lengths = np.linalg.norm(stacked, axis=1)
    if np.any(lengths == 0.0):
        raise ParameterError(
            "positions, base_tangent, end_tangent: consecutive points must differ and tangents "
            "be nonzero"
        )
    unit = stacked / lengths[:, None]
    cosines = np.clip(np.sum(unit[1:] * unit[:-1], axis=1), -1.0, 1.0)
    return float(np.sum(np.arccos(cosines)))


def fit_channel_friction(
    proximal_tension: Sequence[float] | np.ndarray,
    distal_tension: Sequence[float] | np.ndarray,
    pulling: Sequence[bool] | np.ndarray,
    wrap_angles: Sequence[float] | np.ndarray,
    *,
    fit_gain: bool = False,
) -> FrictionEstimate:
    r"""Fit the capstan friction coefficient to tensions measured while pulling and releasing.

    Model (capstan law; Kato et al. 2015): with the tendon sliding toward the motor (pulling),
    friction holds the distal end back, and the other way when releasing:

    .. math::

        \log \frac{T_{distal}}{T_{proximal}} = g - d\, \mu\, \theta, \qquad
        d = +1 \text{ pulling}, -1 \text{ releasing},

    with :math:`\theta` the wrap angle of the channel (:func:`wrap_angle` of the measured or
    modelled shape) and :math:`g` an optional log gain between the two load cells (identified
    from the hysteresis, which a gain does not produce). Linear least squares in the log
    ratio, which weighs relative tension errors equally.

    Args:
        proximal_tension: Tension at the motor, (F,) [N], > 0.
        distal_tension: Tension at the tendon's anchor (a distal load cell), (F,) [N], > 0.
        pulling: Whether the tendon was being pulled (True) or released (False), (F,).
        wrap_angles: Wrap angle of the channel at each sample, (F,) [rad], >= 0.
        fit_gain: Also fit the log gain :math:`g` (needs both directions).

    Raises:
        ParameterError: On mismatched, non-finite or non-positive inputs, or data that do not
            identify the coefficient (no wrap, or one direction only with ``fit_gain``).
    """
    proximal, distal = _paired(
        proximal_tension, distal_tension, "proximal_tension", "distal_tension"
    )
    theta = finite_array(wrap_angles, "wrap_angles", [len(proximal)])
    direction_raw = np.asarray(pulling)
    if direction_raw.shape != proximal.shape or direction_raw.dtype != bool:
        raise ParameterError(
            f"pulling: expected {len(proximal)} bools (True = pulling), got {brief(pulling)}"
        )
    for name, values in (("proximal_tension", proximal), ("distal_tension", distal)):
        if np.any(values <= 0.0):
            raise ParameterError(f"{name}: tensions must be > 0 N, got {brief(values)}")
    if np.any(theta < 0.0):
        raise ParameterError(f"wrap_angles: must be >= 0 rad, got {brief(theta)}")
    d = np.where(direction_raw, 1.0, -1.0)
    columns = [-d * theta]
    if fit_gain:
        columns.append(np.ones_like(theta))
    A = np.stack(columns, axis=1)
    both = bool(np.any(direction_raw)) and not bool(np.all(direction_raw))
    if len(theta) < A.shape[1] + 1 or not np.any(theta > 0.0) or (fit_gain and not both):
        raise ParameterError(
            f"pulling, wrap_angles: {len(theta)} samples do not identify the friction "
            "coefficient; need samples with a wrap angle > 0"
            + (", pulling and releasing (fit_gain)" if fit_gain else "")
        )
    x, variance, covariance = _linear_fit(A, np.log(distal / proximal), None, "")
    return FrictionEstimate(
        friction_coefficient=float(x[0]),
        friction_coefficient_std=float(np.sqrt(covariance[0, 0])),
        log_gain=float(x[1]) if fit_gain else 0.0,
        residual_std=float(np.sqrt(variance)),
    )


# ------------------------------------------------------------------------------ registration
@dataclass(frozen=True)
class TrackerRegistration:
    """Rigid transform from the tracker frame to the catheter base frame.

    ``position_in_base = rotation_tracker_to_base @ position_in_tracker + translation``.

    Attributes:
        rotation_tracker_to_base: Rotation, (3, 3) [-].
        translation: Origin of the tracker frame in the base frame, (3,) [m].
        rotation_std: Standard deviation of the rotation error, as a base-frame rotation
            vector, (3,) [rad].
        translation_std: Standard deviation of the translation, (3,) [m].
        covariance: Covariance of (rotation vector, translation), (6, 6) [rad, m].
        residual_rms: RMS distance of the registered points from their targets [m].
    """

    rotation_tracker_to_base: np.ndarray
    translation: np.ndarray
    rotation_std: np.ndarray
    translation_std: np.ndarray
    covariance: np.ndarray
    residual_rms: float

    def to_base(self, position_in_tracker: np.ndarray) -> np.ndarray:
        """Map points (..., 3) from the tracker frame to the base frame [m]."""
        points = np.asarray(position_in_tracker, dtype=float)
        return points @ self.rotation_tracker_to_base.T + self.translation


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def register_tracker(
    position_in_tracker: Sequence[Sequence[float]] | np.ndarray,
    position_in_base: Sequence[Sequence[float]] | np.ndarray,
    *,
    position_std: float | None = None,
) -> TrackerRegistration:
    r"""Least-squares rigid registration of paired points (Kabsch 1976; Umeyama 1991).

    Finds :math:`R, t` minimizing :math:`\sum_i \|R a_i + t - b_i\|^2` by the SVD of the
    cross-covariance of the centred points (with the reflection correction of Umeyama). The
    covariance linearizes the residual in a base-frame rotation vector :math:`\delta` and
    :math:`t`: :math:`\partial r_i / \partial \delta = -[R a_i]_\times`,
    :math:`\partial r_i / \partial t = I`.

    Args:
        position_in_tracker: Points measured in the tracker frame, (N, 3) [m], N >= 3, not
            collinear.
        position_in_base: The same points in the base frame (the model's rest shape, or known
            points of the fixture), (N, 3) [m].
        position_std: Noise of each coordinate of the residual (both point sets together) [m];
            ``None``: estimated from the residuals.

    Raises:
        ParameterError: On mismatched or non-finite arrays, fewer than 3 points, or collinear
            points (the rotation about their line is not identified).
    """
    a = finite_array(position_in_tracker, "position_in_tracker", [None, 3])
    b = finite_array(position_in_base, "position_in_base", [len(a), 3])
    if len(a) < 3:
        raise ParameterError(f"position_in_tracker: at least 3 points are needed, got {len(a)}")
    a_mean, b_mean = a.mean(axis=0), b.mean(axis=0)
    a_c, b_c = a - a_mean, b - b_mean
    spread = np.linalg.svd(a_c, compute_uv=False)
    # Relative spread below 1e-9: the points lie on a line up to rounding of metre-scale data.
    if spread[1] <= 1e-9 * max(spread[0], 1e-300):
        raise ParameterError(
            "position_in_tracker: the points are collinear; the rotation about their line is "
            "not identified (use points of a bent shape or a fixture)"
        )
    U, _, Vt = np.linalg.svd(b_c.T @ a_c)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    t = b_mean - R @ a_mean
    residual = a @ R.T + t - b
    rotated = a @ R.T
    J = np.zeros((3 * len(a), 6))
    for i, p in enumerate(rotated):
        J[3 * i : 3 * i + 3, :3] = -_skew(p)
        J[3 * i : 3 * i + 3, 3:] = np.eye(3)
    if position_std is None:
        variance = float(np.sum(residual**2)) / (3 * len(a) - 6)
    else:
        variance = positive_float(position_std, "position_std") ** 2
    covariance = variance * np.linalg.inv(J.T @ J)
    std = np.sqrt(np.diag(covariance))
    return TrackerRegistration(
        rotation_tracker_to_base=R,
        translation=t,
        rotation_std=std[:3],
        translation_std=std[3:],
        covariance=covariance,
        residual_rms=float(np.sqrt(np.mean(np.sum(residual**2, axis=1)))),
    )
