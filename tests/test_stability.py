r"""No folded or unstable equilibrium is ever reported as converged (issue 11, item 1).

Yaftian's preset at 50 links, pushed beyond the validated range in four ways: a dead lateral tip
load up to alpha = F L^2 / EI = 200, a tendon tension far above what the channel geometry
allows, an axial compression above the first buckling load, and an initial guess far from the
solution. Each case either gives the stable equilibrium that a slow load continuation reaches
(checked against the elastica, which shares no code with the library, and against a slow load
ramp of the solver) or raises :class:`models.ConvergenceError`; it never returns a folded or an
unstable shape as converged. Every case runs through three entry points: a fresh
:class:`models.StaticsSolver`, :meth:`models.PRBChain.solve_statics`, and a solver warm-started
by a mild solve of the same kind just before the hard one.

Stability: the tangent :math:`H = \partial r / \partial q` at a converged equilibrium under dead
loads is the Hessian of the potential energy; a stable equilibrium has a positive definite
symmetric part.
"""

from __future__ import annotations

import numpy as np
import pytest

from models import (
    Configuration,
    ConvergenceError,
    ParameterError,
    PointLoad,
    StaticsSolver,
    presets,
)
from tests.references import (
    buckled_column_tip,
    column_elastica_shooting,
    cosserat_rod,
    elastica_shooting,
    elastica_tip,
)

N_LINKS = 50
ENTRY_POINTS = ("solver", "chain", "warm")

#: Tip position against the elastica [fraction of L]: the O(h^2) discretization error of the
#: chain at 50 links is 1.4e-4 L (alpha = 12) to 5.7e-4 L (alpha = 200); the wrong branches
#: the issue reports are more than 1 L away.
ELASTICA_TIP_TOL = 2e-3
#: Tip angle against the elastica [deg]: measured error 2e-3 deg at 50 links; the wrong branches
#: are more than 180 deg away.
ELASTICA_ANGLE_TOL = 0.1
#: Tip position against the post-buckled column [fraction of L]: measured 8e-4 L (2 P_cr) and
#: 1.2e-3 L (4 P_cr) at 50 links on the stable branch; the straight shape is 0.6 L or more away.
COLUMN_TIP_TOL = 3e-3
#: Joint angles of two solves of the same discrete equilibrium [rad]: each is converged to a
#: residual of about 1e-12 N*m with a smallest stiffness eigenvalue of about 0.5 N*m/rad
#: (condition number about 3), so they agree to about 1e-11 rad; 1e-8 rad leaves margin for a
#: solver that stops earlier within its tolerance, and is far below any other branch.
SAME_EQUILIBRIUM_TOL = 1e-8
#: Eigenvalues of the symmetric tangent are computed to eps * |H| and the equilibrium holds to
#: a relative residual of 1e-10, so a mode that is neutral by symmetry (the bending plane of
#: a column under a pure axial load may turn about the load) shows as |lambda| below 1e-8 |H|.
NEUTRAL_RTOL = 1e-8


@pytest.fixture(scope="module")
def catheter():
    return presets.yaftian()


@pytest.fixture(scope="module")
def chain(catheter):
    return catheter.discretize(n_links=N_LINKS)


@pytest.fixture(scope="module")
def bending_stiffness(catheter):
    (section,) = catheter.sections  # the preset is uniform: alpha is defined with its EI
    return section.bending_stiffness


# ---------------------------------------------------------------------------- helpers
def solve(chain, entry, tensions, loads, mild, q0=None):
    """Solve through one entry point; ``mild`` = (tensions, loads) solved first by "warm"."""
    if entry == "chain":
        return chain.solve_statics(tensions, loads, q0=q0)
    solver = StaticsSolver(chain)
    if entry == "warm":
        solver.solve(*mild)
    return solver.solve(tensions, loads, q0=q0)


def solve_or_raise(chain, entry, tensions, loads, mild, q0=None):
    """The equilibrium, or ``None`` if the solver honestly raised ConvergenceError."""
    try:
        return solve(chain, entry, tensions, loads, mild, q0=q0)
    except ConvergenceError:
        return None


def symmetric_eigenvalues(eq):
    H = np.asarray(eq.tangent)
    assert H.shape == (eq.chain.nv, eq.chain.nv)
    return np.linalg.eigvalsh(0.5 * (H + H.T))


def assert_stable(eq, what, neutral_modes=0):
    """A stable, in-range equilibrium: positive definite stiffness, every |q| < pi/2.

    ``neutral_modes`` smallest eigenvalues may be zero within :data:`NEUTRAL_RTOL` (modes that a
    symmetry of the load makes neutral); the next one must be positive.
    """
    q_max = float(np.max(np.abs(eq.q)))
    assert q_max < 0.5 * np.pi, f"{what}: joint angle {q_max:.3f} rad beyond pi/2"
    lam = symmetric_eigenvalues(eq)
    floor = NEUTRAL_RTOL * float(np.max(np.abs(lam)))
    for k in range(neutral_modes):
        assert lam[k] > -floor, f"{what}: eigenvalue {k} = {lam[k]:.3e} < 0 (unstable)"
    assert lam[neutral_modes] > 0.0, (
        f"{what}: smallest stiffness eigenvalue {lam[neutral_modes]:.3e} N*m/rad is not positive"
        " (an unstable equilibrium reported as converged)"
    )


def assert_not_folded(eq, what):
    """No link turns back on the previous one (a chain folded onto itself, tip at the base)."""
    chain = eq.chain
    t = eq.tangents(chain.link_midpoints)
    cosines = np.sum(t[1:] * t[:-1], axis=1)
    worst = int(np.argmin(cosines)) if len(cosines) else 0
    assert np.all(cosines > 0.0), (
        f"{what}: links {worst} and {worst + 1} at {np.degrees(np.arccos(cosines[worst])):.1f} deg"
        " (folded back)"
    )


def planar_tip_angle(eq):
    """Tangent angle at the tip from +z toward +x, unwrapped along the backbone [rad]."""
    L = eq.chain.catheter.length
    t = eq.tangents(np.linspace(0.0, L, 8 * eq.chain.n_links + 1))
    return float(np.unwrap(np.arctan2(t[:, 0], t[:, 2]))[-1])


def tip_load(alpha, bending_stiffness, L):
    return PointLoad(L, force=[alpha * bending_stiffness / L**2, 0.0, 0.0])


# ------------------------------------------------------------- dead lateral tip load
RAMP_CHECKPOINTS = (12.0, 18.0, 20.0, 100.0, 200.0)


#: Largest change of the tip angle in one step of the slow ramp [rad]: 8 deg is small against
#: the distance to the other equilibria (more than 180 deg of tip angle), so Newton from the
#: previous step stays on the branch that leaves the straight rest shape.
RAMP_MAX_STEP = np.radians(8.0)


@pytest.fixture(scope="module")
def load_ramp(chain, catheter, bending_stiffness):
    """The tip-load path in small warm-started steps, up to alpha = 200.

    alpha += 0.25 up to 2, += 0.5 up to 20, then by factors of 1.1 (the tip angle barely moves
    there: 88 to 90 deg). Returns the joint angles at :data:`RAMP_CHECKPOINTS`.
    """
    L = catheter.length
    solver = StaticsSolver(chain)
    alphas = np.concatenate(
        [
            np.arange(0.25, 2.0, 0.25),
            np.arange(2.0, 20.0, 0.5),
            20.0 * 1.1 ** np.arange(0, 25),
            RAMP_CHECKPOINTS,
        ]
    )
    alphas = np.unique(alphas[alphas <= max(RAMP_CHECKPOINTS)])
    q, angle = chain.neutral(), 0.0
    checkpoints = {}
    for alpha in alphas:
        eq = solver.solve([0.0, 0.0], [tip_load(alpha, bending_stiffness, L)], q0=q)
        q, previous, angle = np.array(eq.q), angle, planar_tip_angle(eq)
        # The ramp must be slow, or it is not the continuation it stands for.
        assert abs(angle - previous) < RAMP_MAX_STEP, f"ramp step to alpha = {alpha:g} too large"
        if alpha in RAMP_CHECKPOINTS:
            # The reference must itself be on the stable branch.
            assert_stable(eq, f"reference ramp at alpha = {alpha}")
            checkpoints[float(alpha)] = q
    return checkpoints


@pytest.mark.parametrize("entry", ENTRY_POINTS)
@pytest.mark.parametrize("alpha", RAMP_CHECKPOINTS)
def test_lateral_tip_load_gives_the_stable_elastica(
    chain, catheter, bending_stiffness, load_ramp, alpha, entry
):
    # Up to alpha = 20 (the range of benchmarks/statics_accuracy.py) the solver must converge:
    # the slow ramp shows the stable equilibrium is reachable. Beyond, it may also raise.
    L = catheter.length
    what = f"{entry}, alpha = {alpha:g}"
    mild = ([0.0, 0.0], [tip_load(2.0, bending_stiffness, L)])
    loads = [tip_load(alpha, bending_stiffness, L)]
    if alpha <= 20.0:
        eq = solve(chain, entry, [0.0, 0.0], loads, mild)
    else:
        eq = solve_or_raise(chain, entry, [0.0, 0.0], loads, mild)
        if eq is None:
            return
    angle = np.degrees(planar_tip_angle(eq))
    assert abs(angle) < 180.0, f"{what}: tip angle {angle:.1f} deg (wound past the base)"
    expected_angle = np.degrees(elastica_shooting(alpha)["theta"][-1])
    assert abs(angle - expected_angle) < ELASTICA_ANGLE_TOL, (
        f"{what}: tip angle {angle:.3f} deg, elastica {expected_angle:.3f} deg"
    )
    x, z = elastica_tip(alpha)
    error = np.linalg.norm(eq.tip_position / L - [x, 0.0, z])
    assert error < ELASTICA_TIP_TOL, f"{what}: tip {error:.2e} L from the elastica"
    assert_stable(eq, what)
    ramp_error = np.max(np.abs(eq.q - load_ramp[alpha]))
    assert ramp_error < SAME_EQUILIBRIUM_TOL, (
        f"{what}: joint angles {ramp_error:.2e} rad from the slow load ramp's equilibrium"
    )


# ------------------------------------------------------------- tendon tension far too high
@pytest.mark.parametrize("entry", ENTRY_POINTS)
@pytest.mark.parametrize("tension", [400.0, 1000.0, 2000.0, 1e4, 1e6])
def test_excessive_tension_raises_or_gives_an_in_range_stable_shape(
    chain, catheter, tension, entry
):
    # Above EI / r^2 (322 N here) the tendon would have to cross the backbone to bend the
    # catheter further: the model has no smooth equilibrium, so raising is the honest answer.
    (section,) = catheter.sections
    limit = section.bending_stiffness / catheter.tendons[0].offset ** 2
    assert tension > limit, "the case must exceed the geometric limit of the tendon"
    what = f"{entry}, T = {tension:g} N"
    eq = solve_or_raise(chain, entry, [tension, 0.0], [], ([1.0, 0.0], []))
    if eq is None:
        return
    assert_stable(eq, what)
    assert_not_folded(eq, what)
    solver = StaticsSolver(chain)
    residual, _ = solver.residual(eq.q, solver.problem([tension, 0.0]), tangent=False)
    torque = tension * catheter.tendons[0].offset  # the tendon's moment at the base [N*m]
    # The solver's own criterion is 1e-10 of the balancing torques; 1e-8 leaves margin.
    assert np.max(np.abs(residual)) < 1e-8 * torque, f"{what}: not an equilibrium"


# ------------------------------------------------------------- axial compression, buckling
@pytest.mark.parametrize("entry", ENTRY_POINTS)
@pytest.mark.parametrize("nudge", [0.0, 1e-3], ids=["no_nudge", "nudge"])
@pytest.mark.parametrize("load_ratio", [2.0, 4.0])
def test_compression_above_buckling_never_returns_the_straight_shape(
    chain, catheter, bending_stiffness, load_ratio, nudge, entry
):
    # Dead tip load along -z, P = load_ratio * P_cr with P_cr = pi^2 EI / (4 L^2) (Euler,
    # clamped-free), plus nudge * P along +x. The straight shape is an equilibrium but unstable.
    L = catheter.length
    critical = np.pi**2 * bending_stiffness / (4.0 * L**2)
    P = load_ratio * critical
    what = f"{entry}, P = {load_ratio:g} P_cr, nudge {nudge:g} P"
    loads = [PointLoad(L, force=[nudge * P, 0.0, -P])]
    mild = ([0.0, 0.0], [PointLoad(L, force=[0.5 * nudge * critical, 0.0, -0.5 * critical])])
    if nudge == 0.0:
        # Raising is allowed; a result must be the buckled column, in whatever plane.
        eq = solve_or_raise(chain, entry, [0.0, 0.0], loads, mild)
        if eq is None:
            return
        expected = buckled_column_tip(load_ratio)
        tip = eq.tip_position / L
        lateral = np.hypot(tip[0], tip[1])
        error = np.hypot(lateral - expected["lateral"], tip[2] - expected["z"])
        assert error < COLUMN_TIP_TOL, (
            f"{what}: tip (lateral {lateral:.4f} L, z {tip[2]:.4f} L), buckled column "
            f"({expected['lateral']:.4f} L, {expected['z']:.4f} L)"
        )
        # The bending plane may turn about the load axis at no cost: one neutral mode.
        assert_stable(eq, what, neutral_modes=1)
        return
    # The nudge selects the plane and the side: the stable buckled shape is the answer.
    eq = solve(chain, entry, [0.0, 0.0], loads, mild)
    axial = P * L**2 / bending_stiffness
    expected = column_elastica_shooting(axial, nudge * axial)
    error = np.linalg.norm(eq.tip_position / L - [expected["x"], 0.0, expected["z"]])
    assert error < COLUMN_TIP_TOL, (
        f"{what}: tip {np.round(eq.tip_position / L, 4)} L, elastica "
        f"({expected['x']:.4f}, 0, {expected['z']:.4f}) L"
    )
    assert_stable(eq, what)


def test_column_references_agree():
    # The shooting with no nudge is the closed-form post-buckled column: both references are
    # right or they would not agree to 1e-9 (integration tolerance 1e-12).
    for load_ratio in (2.0, 4.0):
        closed = buckled_column_tip(load_ratio)
        shot = column_elastica_shooting(load_ratio * np.pi**2 / 4.0)
        assert abs(closed["lateral"] - shot["x"]) < 1e-9
        assert abs(closed["z"] - shot["z"]) < 1e-9
        assert abs(closed["tip_angle"] - shot["tip_angle"]) < 1e-9


# ------------------------------------------------------------- initial guess far away
@pytest.fixture(scope="module")
def moderate_case(chain, catheter, bending_stiffness):
    """A moderate 3D tip load (alpha 2 along x, 1 along y) and its equilibrium from straight."""
    L = catheter.length
    scale = bending_stiffness / L**2
    load = PointLoad(L, force=[2.0 * scale, 1.0 * scale, 0.0])
    eq = StaticsSolver(chain).solve([0.0, 0.0], [load])
    reference = cosserat_rod(
        L,
        [(s.length, s.bending_stiffness, s.torsional_stiffness) for s in catheter.sections],
        loads=[(L, load.force, load.moment)],
        eval_arc_lengths=[L],
    )
    # The answer without q0 is itself right (0.2 % of L: the 50-link discretization error).
    error = np.linalg.norm(eq.tip_position - reference["tip_position"])
    assert error < 2e-3 * L, f"reference solve {error / L:.2e} L from the Cosserat rod"
    assert_stable(eq, "reference solve from straight")
    return load, np.array(eq.q)


@pytest.mark.parametrize("entry", ENTRY_POINTS)
@pytest.mark.parametrize("value", [1e3, np.pi], ids=["1e3_rad", "pi"])
def test_far_initial_guess_gives_the_same_equilibrium_or_raises(
    chain, catheter, bending_stiffness, moderate_case, value, entry
):
    load, expected_q = moderate_case
    L = catheter.length
    what = f"{entry}, q0 = {value:g} rad everywhere"
    mild = ([0.0, 0.0], [tip_load(0.5, bending_stiffness, L)])
    try:
        eq = solve(chain, entry, [0.0, 0.0], [load], mild, q0=np.full(chain.nv, value))
    except (ParameterError, ConvergenceError):
        return
    s = np.linspace(0.0, L, 41)
    expected_positions = Configuration(chain, expected_q).positions(s)
    shape_error = np.max(np.linalg.norm(eq.positions(s) - expected_positions, axis=1))
    # Same tolerance in length: SAME_EQUILIBRIUM_TOL rad times the length the angles act on.
    assert shape_error < SAME_EQUILIBRIUM_TOL * L, (
        f"{what}: backbone {shape_error * 1e3:.3f} mm from the equilibrium reached from straight"
    )
    # The same shape with other joint coordinates (an equivalent Euler-angle triple such as
    # (a + pi, pi - b, c + pi), or angles off by turns) is still out of range.
    error = np.max(np.abs(eq.q - expected_q))
    assert error < SAME_EQUILIBRIUM_TOL, (
        f"{what}: the backbone is right but the joint angles are {error:.2e} rad from those "
        "reached from straight (an out-of-range representation of the same shape)"
    )
    assert_stable(eq, what)


# ----------------------------------------------------------------------------- the observer
# The observer fits the equilibrium jointly with the contact forces (its own Gauss-Newton on
# the statics residual), so the same promise is checked there: a fitted shape that is not a
# stable equilibrium within range is never reported ok.


def test_observer_never_calls_a_fit_to_an_impossible_load_ok(catheter, chain):
    from models import sensors
    from observer import ContactObserver, EstimateStatus, ShapeMeasurement

    L = catheter.length
    eq = chain.solve_statics([0.5, 0.0], [PointLoad(L, [0.1, 0.0, 0.0])])
    s = np.linspace(L / 32, L, 32)
    positions = sensors.read_positions(eq, s, 1e-4, np.random.default_rng(0))
    shape = ShapeMeasurement(arc_lengths=s, positions=positions, position_std=1e-4)
    for tension in (400.0, 2000.0, 1e4, 1e6):  # the tensions that folded the statics
        observer = ContactObserver(catheter, n_links=50, max_contacts=1, contact_locations=[L])
        estimate = observer.estimate(tensions=[tension, 0.0], shape=shape)
        assert estimate.status is not EstimateStatus.OK, (tension, estimate.status)
    observer = ContactObserver(catheter, n_links=50, max_contacts=1, contact_locations=[L])
    assert observer.estimate(tensions=[0.5, 0.0], shape=shape).status is EstimateStatus.OK


@pytest.mark.parametrize("angle", [0.5 * np.pi + 0.1, np.pi])
def test_observer_linearization_flags_shapes_out_of_range(catheter, angle):
    from observer import ContactObserver, ShapeMeasurement
    from observer.measurement import MeasurementModel

    observer = ContactObserver(catheter, n_links=20, max_contacts=1)
    chain = observer.chain
    s = np.linspace(0.002, catheter.length, 8)
    rest = chain.solve_statics([0.0, 0.0])
    shape = ShapeMeasurement(arc_lengths=s, positions=rest.positions(s), position_std=1e-4)

    model = MeasurementModel(chain, shape)
    tensions = np.array([0.1, 0.0])
    folded = np.full(chain.nv, angle)  # every joint beyond the PRB range
    geometry = observer._linearizer.geometry(folded, tensions, [], np.zeros((0, 3)), model)
    assert geometry is None or not geometry.stable
    straight = observer._linearizer.geometry(chain.neutral(), tensions, [], np.zeros((0, 3)), model)
    assert straight is not None and straight.stable
