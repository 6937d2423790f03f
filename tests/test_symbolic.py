"""The CasADi chain of models.symbolic against Pinocchio and the numeric statics.

`models.symbolic` is a second implementation of the chain's kinematics, strains, tendon model and
equilibrium residual; these tests compare it with the first (Pinocchio forward kinematics, and
`Configuration` / `StaticsSolver`) at seeded random configurations of realistic size (0.05 rad
per joint), at arc lengths that include the base, the tip, section ends, tendon anchors, joints,
the base stub and points between joints.
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from models import Configuration, ParameterError, PointLoad, StaticsSolver, Tendon, presets
from models.strain import joint_strain
from models.symbolic import SymbolicChain
from models.tendons import tendon_state

#: Positions [m]. Both sides multiply n_links rotations in double precision from the same link
#: offsets (those of the URDF, 12 significant digits): rounding is at most about n * eps * L =
#: 4e-15 m for 50 links on 0.34 m (measured: 0, the same operations in the same order). Tight
#: enough to see offsets that are not rounded as the URDF rounds them (3e-13 m on khan) and any
#: wrong axis, offset or link assignment (>= 1e-6 m at 0.05 rad per joint).
POSITION_ATOL = 1e-13
#: Rotation entries [-]: rounding n * eps ~ 1e-14 for 50 links, with the same margin.
ROTATION_ATOL = 1e-13
#: Relative to the largest entry, for strains, curvatures, tensions, residuals and tangents: the
#: two sides evaluate the same closed-form expressions in a different order (CasADi's automatic
#: derivatives against hand-written ones), so they agree to rounding, about 1e-15; 1e-12 leaves
#: room for sums with cancellation, and any modelling difference is >= 1e-6 relative.
RTOL = 1e-12
#: Joint angles of the random configurations [rad]: a strongly bent but realistic chain.
Q_SCALE = 0.05
#: Random configurations per test.
N_CONFIGURATIONS = 3


def relative_error(actual, expected):
    return float(np.max(np.abs(actual - expected)) / max(np.max(np.abs(expected)), 1e-300))


def helical_friction(catheter):
    """The two-section catheter with channel friction and a helical channel."""
    return replace(
        catheter,
        tendons=(
            Tendon(1.2e-3, 0.3, friction_coefficient=0.2),
            Tendon(1.2e-3, 2.2, anchor=0.045, friction_coefficient=0.1, helix_pitch=0.03),
        ),
    )


CHAINS = {
    "two_section": lambda cat: cat.discretize(16),
    "two_section_no_torsion": lambda cat: cat.discretize(16, torsion=False),
    "helical_friction": lambda cat: helical_friction(cat).discretize(16),
    "helical_friction_no_torsion": lambda cat: helical_friction(cat).discretize(16, torsion=False),
    "back2016_friction": lambda cat: presets.back2016().discretize(12),
    "khan_no_tendons": lambda cat: presets.khan().discretize(12),
}


@pytest.fixture(params=list(CHAINS))
def chain(request, two_section_catheter):
    return CHAINS[request.param](two_section_catheter)


@pytest.fixture
def symbolic(chain):
    return SymbolicChain(chain)


def configurations(chain, rng):
    return [rng.normal(scale=Q_SCALE, size=chain.nv) for _ in range(N_CONFIGURATIONS)]


def sample_arc_lengths(chain, rng):
    """About 20 arc lengths: base, tip, breakpoints, joints, base stub, random points."""
    cat = chain.catheter
    joints = chain.joint_arc_lengths
    special = [0.0, cat.length, *cat.section_ends, *(t.anchor for t in cat.tendons)]
    s = np.concatenate(
        [
            special,
            joints[[0, len(joints) // 2, -1]],
            [0.5 * joints[0]],
            rng.uniform(0, cat.length, 12),
        ]
    )
    return np.unique(np.minimum(s, cat.length))


def tensions_for(chain, rng):
    return rng.uniform(0.2, 0.8, size=chain.catheter.n_tendons)


def loads_between_joints(chain):
    """A force with a moment and a bare force, both strictly between two joints."""
    length = chain.catheter.length
    loads = [
        PointLoad(0.37 * length, force=[0.05, -0.1, 0.02], moment=[1e-3, 0.0, 2e-3]),
        PointLoad(0.81 * length, force=[0.0, 0.08, -0.1]),
    ]
    s = np.array([load.arc_length for load in loads])
    assert not np.any(np.isclose(s[:, None], chain.joint_arc_lengths[None, :], atol=1e-9))
    return loads


# ---------------------------------------------------------------------- kinematics
def test_link_frames_match_pinocchio(chain, symbolic, rng):
    for q in configurations(chain, rng):
        frames = Configuration(chain, q).frames  # Pinocchio forward kinematics
        origins, rotations = symbolic.link_frames(q)
        np.testing.assert_allclose(origins.T, frames.origins, rtol=0, atol=POSITION_ATOL)
        np.testing.assert_allclose(np.array(rotations), frames.rotations, atol=ROTATION_ATOL)


def test_positions_match_configuration(chain, symbolic, rng):
    s = sample_arc_lengths(chain, rng)
    assert 18 <= len(s) <= 24
    for q in configurations(chain, rng):
        expected = Configuration(chain, q).positions(s)
        np.testing.assert_allclose(symbolic.positions(q, s).T, expected, atol=POSITION_ATOL)


def test_tangents_match_configuration(chain, symbolic, rng):
    s = sample_arc_lengths(chain, rng)  # the base stub included
    tangent = symbolic.tangent_function(symbolic.links_at(s))
    for q in configurations(chain, rng):
        expected = Configuration(chain, q).tangents(s)
        np.testing.assert_allclose(np.array(tangent(q)).T, expected, atol=ROTATION_ATOL)


def test_fifty_link_chain_matches_pinocchio(rng):
    chain = presets.yu_ablation().discretize(50)  # two sections, the shipped discretization
    symbolic = SymbolicChain(chain)
    s = np.linspace(0.0, chain.catheter.length, 21)
    for q in configurations(chain, rng):
        configuration = Configuration(chain, q)
        np.testing.assert_allclose(
            symbolic.positions(q, s).T, configuration.positions(s), atol=POSITION_ATOL
        )
        np.testing.assert_allclose(
            symbolic.tip_rotation(q), configuration.tip_rotation, atol=ROTATION_ATOL
        )


def test_point_function_is_continuous_in_arc_length(chain, symbolic, rng):
    """Fixed links, moving points: the derivative in s is the link tangent, joints are shared."""
    s = sample_arc_lengths(chain, rng)
    links = symbolic.links_at(s)
    assert links == tuple(chain.link_index(s))
    lower, upper = symbolic.arc_length_bounds(links)
    assert np.all((lower <= s) & (s <= upper))
    point = symbolic.point_function(links)
    s_sym = ca.SX.sym("s", len(s))
    q_sym = ca.SX.sym("q", chain.nv)
    rate = ca.Function("rate", [q_sym, s_sym], [ca.jacobian(point(q_sym, s_sym), s_sym)])
    # The link that ends at each interior joint, extended to it, meets the next link there.
    joints = chain.joint_arc_lengths[1:]
    proximal = symbolic.point_function(np.arange(chain.n_links - 1))
    distal = symbolic.point_function(np.arange(1, chain.n_links))
    for q in configurations(chain, rng):
        # positions are stacked column by column: d p_i / d s_i sits in rows 3i..3i+2.
        jac = np.array(rate(q, s)).reshape(len(s), 3, len(s))
        tangents = np.array([jac[i, :, i] for i in range(len(s))])
        np.testing.assert_allclose(
            tangents, Configuration(chain, q).tangents(s), atol=ROTATION_ATOL
        )
        np.testing.assert_allclose(
            np.array(proximal(q, joints)), np.array(distal(q, joints)), atol=POSITION_ATOL
        )


def test_curvatures_strains_and_tip_match(chain, symbolic, rng):
    s = sample_arc_lengths(chain, rng)
    for q in configurations(chain, rng):
        configuration = Configuration(chain, q)
        psi = joint_strain(q.reshape(chain.n_links, chain.dof_per_joint), order=0)[0]
        assert relative_error(np.array(symbolic.strain(q)).T, psi) < RTOL
        expected = configuration.curvatures(s)
        assert relative_error(symbolic.curvatures(q, s).T, expected) < RTOL
        np.testing.assert_allclose(
            symbolic.tip_rotation(q), configuration.tip_rotation, atol=ROTATION_ATOL
        )
        np.testing.assert_allclose(
            symbolic.tip_position(q), configuration.tip_position, atol=POSITION_ATOL
        )


def test_symbolic_q_gives_expressions(chain, symbolic, rng):
    """SX and MX joint angles give CasADi expressions that evaluate to the numeric values."""
    s = sample_arc_lengths(chain, rng)
    q = configurations(chain, rng)[0]
    for kind in (ca.SX, ca.MX):
        q_sym = kind.sym("q", chain.nv)
        origins, rotations = symbolic.link_frames(q_sym)
        outputs = [symbolic.positions(q_sym, s), symbolic.curvatures(q_sym, s), origins]
        outputs += [rotations[-1], symbolic.tip_position(q_sym)]
        assert all(isinstance(out, kind) for out in outputs)
        values = [np.array(v) for v in ca.Function("f", [q_sym], outputs)(q)]
        np.testing.assert_allclose(values[0], symbolic.positions(q, s), atol=POSITION_ATOL)
        np.testing.assert_allclose(values[1], symbolic.curvatures(q, s), rtol=RTOL, atol=0)
        np.testing.assert_allclose(values[2], symbolic.link_frames(q)[0], atol=POSITION_ATOL)
        np.testing.assert_allclose(values[3], symbolic.tip_rotation(q), atol=ROTATION_ATOL)
        np.testing.assert_allclose(values[4].ravel(), symbolic.tip_position(q), atol=POSITION_ATOL)


# ---------------------------------------------------------------------- statics
GRAVITY = {"no_gravity": None, "oblique_gravity": [2.0, -5.0, -8.0]}  # [m/s^2], |g| ~ 9.6


@pytest.mark.parametrize("gravity", list(GRAVITY.values()), ids=list(GRAVITY))
def test_residual_matches_statics(chain, symbolic, rng, gravity):
    solver = StaticsSolver(chain)
    loads = loads_between_joints(chain)
    s = np.array([load.arc_length for load in loads])
    forces = np.array([load.force for load in loads]).T
    moments = np.array([load.moment for load in loads]).T
    with_moments = symbolic.residual_function(symbolic.links_at(s), gravity=gravity, moments=True)
    forces_only = symbolic.residual_function(symbolic.links_at(s[1:]), gravity=gravity)
    unloaded = symbolic.residual_function((), gravity=gravity)
    for q in configurations(chain, rng):
        tensions = tensions_for(chain, rng)

        def numeric(loads, q=q, tensions=tensions):
            return solver.residual(q, solver.problem(tensions, loads, gravity), tangent=False)[0]

        both = numeric(loads)
        actual = np.array(with_moments(q, tensions, forces, s, moments)).ravel()
        assert relative_error(actual, both) < RTOL
        actual = np.array(forces_only(q, tensions, forces[:, 1:], s[1:])).ravel()
        assert relative_error(actual, numeric(loads[1:])) < RTOL
        none = numeric(())
        actual = np.array(unloaded(q, tensions, np.zeros((3, 0)), [])).ravel()
        assert relative_error(actual, none) < RTOL
        assert relative_error(symbolic.residual(q, tensions, loads, gravity)[0], both) < RTOL
        # The loads matter far beyond RTOL, so a wrong load term could not pass.
        assert relative_error(none, both) > 1e3 * RTOL


@pytest.mark.parametrize("gravity", list(GRAVITY.values()), ids=list(GRAVITY))
def test_selected_residual_matches_fixed_links(chain, symbolic, rng, gravity):
    # Links as an input (one function for every assignment) against links fixed at build
    # time, on random points including the base stub; points and tangents against Pinocchio.
    function = symbolic.selected_residual_function(3, gravity=gravity)
    for q in configurations(chain, rng):
        s = np.sort(rng.uniform(0.0, chain.catheter.length, 3))
        s[0] = 0.5 * chain.joint_arc_lengths[0]  # on the base stub
        forces = rng.normal(scale=0.1, size=(3, 3))
        tensions = tensions_for(chain, rng)
        fixed = symbolic.residual_function(symbolic.links_at(s), gravity=gravity)
        expected = np.array(fixed(q, tensions, forces, s)).ravel()
        residual, points, tangents = function(q, tensions, forces, s, symbolic.link_selection(s))
        assert relative_error(np.array(residual).ravel(), expected) < RTOL
        configuration = Configuration(chain, q)
        np.testing.assert_allclose(
            np.array(points).T, configuration.positions(s), atol=POSITION_ATOL
        )
        np.testing.assert_allclose(
            np.array(tangents).T, configuration.tangents(s), atol=ROTATION_ATOL
        )


def test_gravity_is_not_negligible(chain):
    """Guard for the gravity cases above: the weights change the residual far beyond RTOL."""
    solver = StaticsSolver(chain)
    tensions = np.zeros(chain.catheter.n_tendons)
    q = np.full(chain.nv, 0.01)
    bare = solver.residual(q, solver.problem(tensions), False)[0]
    heavy = solver.residual(q, solver.problem(tensions, gravity=GRAVITY["oblique_gravity"]), False)
    assert relative_error(bare, heavy[0]) > 1e3 * RTOL


@pytest.mark.parametrize("gravity", list(GRAVITY.values()), ids=list(GRAVITY))
def test_tangent_matches_statics(chain, symbolic, rng, gravity):
    """CasADi's dr/dq against the hand-written tangent (elastic, tendon, friction, loads)."""
    solver = StaticsSolver(chain)
    loads = loads_between_joints(chain)
    s = np.array([load.arc_length for load in loads])
    forces = np.array([load.force for load in loads]).T
    moments = np.array([load.moment for load in loads]).T
    function = symbolic.residual_function(
        symbolic.links_at(s), gravity=gravity, moments=True, jacobian=True
    )
    for q in configurations(chain, rng):
        tensions = tensions_for(chain, rng)
        residual, tangent = solver.residual(q, solver.problem(tensions, loads, gravity), True)
        actual_residual, actual_tangent = function(q, tensions, forces, s, moments)
        assert relative_error(np.array(actual_residual).ravel(), residual) < RTOL
        assert relative_error(np.array(actual_tangent), tangent) < RTOL


def test_residual_derivative_in_arc_length(chain, symbolic, rng):
    """dr/ds of a contact: -(dJ/ds)^T f (Configuration) and central differences."""
    loads = loads_between_joints(chain)
    s = np.array([load.arc_length for load in loads])
    forces = np.array([load.force for load in loads]).T
    function = symbolic.residual_function(symbolic.links_at(s))
    q_sym = ca.SX.sym("q", chain.nv)
    t_sym = ca.SX.sym("t", chain.catheter.n_tendons)
    s_sym = ca.SX.sym("s", len(s))
    derivative = ca.Function(
        "dr_ds", [q_sym, t_sym, s_sym], [ca.jacobian(function(q_sym, t_sym, forces, s_sym), s_sym)]
    )
    # r is affine in s on a fixed link (p = o + (s - s_k) R e3), so central differences have no
    # truncation error; rounding is eps |r| / step ~ 1e-16 * 0.1 / 1e-6 = 1e-11 against
    # derivatives ~ 1e-2 N: 1e-7 relative has margin.
    step, fd_rtol = 1e-6, 1e-7
    for q in configurations(chain, rng):
        tensions = tensions_for(chain, rng)
        actual = np.array(derivative(q, tensions, s))
        rates = Configuration(chain, q).position_jacobian_rates(s)  # (C, 3, nv)
        expected = -np.einsum("cin,ic->nc", rates, forces)
        assert relative_error(actual, expected) < RTOL
        for c in range(len(s)):
            ds = np.zeros(len(s))
            ds[c] = step
            plus = np.array(function(q, tensions, forces, s + ds)).ravel()
            minus = np.array(function(q, tensions, forces, s - ds)).ravel()
            assert relative_error(actual[:, c], (plus - minus) / (2 * step)) < fd_rtol


def test_friction_helix_and_follower_loads(two_section_catheter, rng):
    """Capstan tensions with a helical channel, and body-frame loads with their stiffness."""
    for torsion in (True, False):
        chain = helical_friction(two_section_catheter).discretize(16, torsion=torsion)
        symbolic = SymbolicChain(chain)
        solver = StaticsSolver(chain)
        loads = [
            PointLoad(0.0237, force=[0.05, -0.1, 0.02], moment=[1e-3, 0, 2e-3]),
            PointLoad(0.06, force=[0.0, 0.1, -0.1], moment=[0, 1e-3, 0], follower=True),
            PointLoad(0.5 * chain.joint_arc_lengths[0], force=[1.0, 0.0, 0.0], follower=True),
        ]
        for q in configurations(chain, rng):
            tensions = tensions_for(chain, rng)
            psi = joint_strain(q.reshape(chain.n_links, -1), order=0)[0]
            state = tendon_state(chain, psi, second_order=False)
            expected = tensions[:, None] * state.attenuation
            # Friction acts: every tendon is below its proximal tension wherever it runs.
            assert np.all((expected < tensions[:, None])[chain.tendon_crosses])
            actual = np.array(symbolic.segment_tensions(q, tensions))
            assert relative_error(actual, expected) < RTOL
            problem = solver.problem(tensions, loads, gravity=[0.0, -9.81, 0.0])
            residual, tangent = solver.residual(q, problem, tangent=True)
            actual_residual, actual_tangent = symbolic.residual(
                q, tensions, loads, gravity=[0.0, -9.81, 0.0], tangent=True
            )
            assert relative_error(actual_residual, residual) < RTOL
            assert relative_error(actual_tangent, tangent) < RTOL


# ---------------------------------------------------------------------- errors
#: name -> (call on (chain, symbolic), expected message). The chain is yaftian with 10 links:
#: nv = 30, two tendons, length 0.04 m.
BAD_INPUTS = {
    "negative_count": (lambda c, s: s.selected_residual_function(-1), "count: expected an integer"),
    "not_a_chain": (lambda c, s: SymbolicChain(c.catheter), "chain: expected a PRBChain"),
    "beyond_tip": (lambda c, s: s.positions(np.zeros(30), [0.05]), r"must lie in \[0, 0.04\]"),
    "before_base": (lambda c, s: s.positions(np.zeros(30), [-1e-3]), r"must lie in \[0, 0.04\]"),
    "arc_lengths_2d": (lambda c, s: s.curvatures(np.zeros(30), [[0.01]]), "scalar or a 1-D array"),
    "arc_length_nan": (lambda c, s: s.links_at([np.nan]), "entries must be finite"),
    "q_too_short": (lambda c, s: s.positions(np.zeros(29), [0.01]), r"q: expected shape \(30\)"),
    "q_infinite": (lambda c, s: s.tip_position(np.full(30, np.inf)), "q: entries must be finite"),
    "symbolic_q_shape": (
        lambda c, s: s.link_frames(ca.SX.sym("q", 31)),
        r"\(30, 1\) CasADi column",
    ),
    "link_past_tip": (lambda c, s: s.point_function([10]), r"indices must lie in \[-1, 9\]"),
    "link_before_stub": (lambda c, s: s.point_function([-2]), r"indices must lie in \[-1, 9\]"),
    "link_not_integer": (lambda c, s: s.point_function([0.5]), r"link indices \(integers\)"),
    "links_2d": (lambda c, s: s.arc_length_bounds([[0, 1]]), "1-D sequence"),
    "gravity_shape": (
        lambda c, s: s.residual_function([0], gravity=[0, -9.81]),
        r"gravity: expected shape \(3\)",
    ),
    "follower_count": (
        lambda c, s: s.residual_function([0, 1], follower=[True]),
        "one flag or 2 flags",
    ),
    "negative_tension": (
        lambda c, s: s.residual(np.zeros(30), [-0.1, 0.0]),
        "tensions: must be >= 0",
    ),
    "tension_count": (lambda c, s: s.residual(np.zeros(30), [0.1]), "expected 2 values"),
    "not_a_load": (
        lambda c, s: s.residual(np.zeros(30), [0.1, 0], [object()]),
        "expected a PointLoad",
    ),
    "load_beyond_tip": (
        lambda c, s: s.residual(np.zeros(30), [0, 0], PointLoad(0.05)),
        r"loads\[\]\.arc_length: must lie in",
    ),
}


@pytest.fixture(scope="module")
def small():
    chain = presets.yaftian().discretize(10)
    assert chain.nv == 30
    return chain, SymbolicChain(chain)


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_inputs_raise_parameter_error(small, case):
    call, message = BAD_INPUTS[case]
    with pytest.raises(ParameterError, match=message):
        call(*small)
