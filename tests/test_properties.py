"""Property-based tests of the statics over random valid catheters, tensions and loads.

Hypothesis draws a catheter (20-200 mm long, 1-4 mm in diameter, 1-3 sections of random EI and
GJ, 0-4 tendons at random angles, offsets, anchors, friction and helix pitch), a discretization
(10-30 links, with or without torsion), tendon tensions and point loads of moderate size, and
checks that

(a) the statics converge or raise :class:`models.ConvergenceError`, never another exception;
(b) a returned equilibrium satisfies the equilibrium residual;
(c) the force, tension and arc-length sensitivities match central finite differences;
(d) under conservative loading (dead loads, frictionless channels) the equilibrium is stable.

"Moderate" keeps every case inside the range the library claims: the tendons alone bend the
catheter by less than 180 deg and never beyond half the geometric limit EI / r^2 (where the
tendon would touch the backbone), and the point loads stay below alpha = |F| L^2 / EI = 2 and
|M| L / EI = 0.5, under the first buckling load of the clamped-free column (alpha = pi^2 / 4).

The examples are derandomized (fixed for a given Hypothesis version) so that CI is deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from hypothesis import HealthCheck, event, given, note, settings
from hypothesis import strategies as st

from models import (
    Catheter,
    ConvergenceError,
    PointLoad,
    Section,
    StaticsSolver,
    Tendon,
)

#: Derandomized, no example database (nothing written next to the tests), no deadline (the
#: first solve of a chain builds its Pinocchio model).
PROPERTY_SETTINGS = {
    "deadline": None,
    "derandomize": True,
    "database": None,
    "suppress_health_check": [HealthCheck.too_slow],
}

#: Relative step of the finite differences: each parameter moves by 1e-5 of the size that bends
#: the catheter by 1 rad, so q moves by about 1e-5 rad. Central differences then have a
#: truncation error of about (1e-5)^2 = 1e-10 relative and a rounding error of (solve accuracy
#: 1e-13 relative) / 1e-5 = 1e-8 relative.
FD_STEP = 1e-5
#: Tolerance of the finite-difference checks, relative to the largest entry: two decades above
#: the error estimate above.
FD_RTOL = 1e-6
#: Residual of a returned equilibrium relative to the largest torque in the balance [-]: the
#: solver's criterion is 1e-10 of its own torque scale; 1e-8 leaves room for the difference
#: between that scale and the one computed here.
RESIDUAL_RTOL = 1e-8
#: Accuracy of the joint angles of a perturbed solve [rad]: converged to a relative residual of
#: 1e-13 plus an absolute floor of 1e-16 of the stiffest joint's stiffness, times the
#: condition number of the tangent (below about 1e3 here; 1e5 leaves margin).
Q_RESOLUTION = 1e-11


@dataclass
class Case:
    """One random statics problem."""

    catheter: Catheter
    n_links: int
    torsion: bool
    tensions: list[float]
    loads: list[PointLoad]

    @property
    def softest(self) -> float:
        """Smallest bending stiffness of the catheter [N*m^2]."""
        return min(section.bending_stiffness for section in self.catheter.sections)

    @property
    def conservative(self) -> bool:
        """Dead loads and frictionless channels: the tangent is the Hessian of an energy."""
        return not any(load.follower for load in self.loads) and not any(
            tendon.friction_coefficient > 0.0 for tendon in self.catheter.tendons
        )


def _fractions(draw, count: int) -> list[float]:
    """``count`` positive fractions adding up to 1, none below 1/9 of the largest."""
    weights = draw(st.lists(st.floats(0.2, 1.8), min_size=count, max_size=count))
    total = sum(weights)
    return [w / total for w in weights]


@st.composite
def catheters(draw) -> Catheter:
    """A valid catheter of random geometry, stiffness and tendon routing."""
    length = draw(st.floats(0.02, 0.2))
    diameter = draw(st.floats(1e-3, 4e-3))
    n_sections = draw(st.integers(1, 3))
    lengths = [length * f for f in _fractions(draw, n_sections)]
    lengths[-1] = length - sum(lengths[:-1])
    sections = []
    for section_length in lengths:
        # EI from 1e-5 to 1e-2 N*m^2 spans the presets (6.4e-5 to 1.5e-2) and softer tips;
        # GJ / EI = 1 / (1 + nu) with Poisson's ratio nu in [0.2, 0.6].
        ei = 10.0 ** draw(st.floats(-5.0, -2.0))
        sections.append(Section(section_length, ei, ei / (1.0 + draw(st.floats(0.2, 0.6)))))
    tendons = []
    for _ in range(draw(st.integers(0, 4))):
        pitch = draw(st.none() | st.floats(1.0, 5.0))
        tendons.append(
            Tendon(
                offset=0.5 * diameter * draw(st.floats(0.3, 1.0)),
                angle=draw(st.floats(0.0, 2.0 * math.pi)),
                anchor=draw(st.none() | st.floats(0.3, 1.0).map(lambda f: f * length)),
                friction_coefficient=draw(st.floats(0.0, 0.2)),
                helix_pitch=None if pitch is None else pitch * length,
            )
        )
    return Catheter(
        length=length,
        outer_diameter=diameter,
        sections=tuple(sections),
        tendons=tuple(tendons),
        name="random",
    )


@st.composite
def cases(draw) -> Case:
    """A catheter, its discretization, tensions and point loads of moderate size."""
    catheter = draw(catheters())
    L = catheter.length
    ei = min(section.bending_stiffness for section in catheter.sections)
    tensions = []
    n_t = max(catheter.n_tendons, 1)
    for tendon in catheter.tendons:
        # A tendon of tension T bends its span by about T r anchor / EI: keep the sum of all
        # bends below pi, and each curvature below half the limit 1 / r (T < EI / (2 r^2)).
        bend_limit = math.pi / n_t * ei / (tendon.offset * tendon.anchor)
        contact_limit = 0.5 * ei / tendon.offset**2
        tensions.append(draw(st.floats(0.0, 1.0)) * min(bend_limit, contact_limit))
    loads = []
    n_loads = draw(st.integers(0, 2))
    for _ in range(n_loads):
        direction = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3)))
        norm = float(np.linalg.norm(direction))
        direction = direction / norm if norm > 1e-3 else np.array([1.0, 0.0, 0.0])
        force = draw(st.floats(0.0, 2.0 / n_loads)) * ei / L**2 * direction
        axis = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3)))
        axis = axis / max(float(np.linalg.norm(axis)), 1.0)  # |axis| <= 1
        moment = draw(st.floats(0.0, 0.5 / n_loads)) * ei / L * axis
        loads.append(
            PointLoad(
                draw(st.floats(0.0, 1.0)) * L,
                force=force,
                moment=moment,
                follower=draw(st.booleans()),
            )
        )
    return Case(catheter, draw(st.integers(10, 30)), draw(st.booleans()), tensions, loads)


def describe(case: Case) -> None:
    """Print the case in a failing example's report (copy-paste ready)."""
    note(f"catheter = {case.catheter!r}")
    note(f"chain = catheter.discretize({case.n_links}, torsion={case.torsion})")
    note(f"tensions = {case.tensions!r}")
    note(f"loads = {case.loads!r}")


def equilibrium_or_none(case: Case):
    """(chain, equilibrium), the equilibrium ``None`` after an honest ConvergenceError (a)."""
    chain = case.catheter.discretize(case.n_links, torsion=case.torsion)
    try:
        eq = StaticsSolver(chain).solve(case.tensions, case.loads)
    except ConvergenceError:
        event("ConvergenceError")
        return chain, None
    event("converged")
    return chain, eq


def torque_scale(chain, case: Case, q: np.ndarray) -> float:
    """Largest torque that enters the balance: elastic, tendon or load [N*m].

    At least the torque that bends the stiffest joint by 1e-3 rad: the solver's absolute floor
    (its documented criterion) is the tolerance times that torque.
    """
    stiffness = chain.joint_stiffness[:, : chain.dof_per_joint].reshape(-1)
    elastic = max(np.abs(stiffness * q).max(), 1e-3 * stiffness.max())
    tendon = sum(T * t.offset for T, t in zip(case.tensions, case.catheter.tendons, strict=True))
    loads = sum(
        np.linalg.norm(load.force) * case.catheter.length + np.linalg.norm(load.moment)
        for load in case.loads
    )
    return float(max(elastic, tendon, loads))


# --------------------------------------------------------------------- (a), (b), (d)
@settings(max_examples=200, **PROPERTY_SETTINGS)
@given(case=cases())
def test_statics_converge_to_an_equilibrium_or_raise(case):
    describe(case)
    chain, eq = equilibrium_or_none(case)  # (a): any other exception fails the test
    if eq is None:
        return
    solver = StaticsSolver(chain)
    residual, _ = solver.residual(
        np.array(eq.q), solver.problem(case.tensions, case.loads), tangent=False
    )
    scale = torque_scale(chain, case, np.array(eq.q))
    error = float(np.max(np.abs(residual), initial=0.0))
    assert error <= RESIDUAL_RTOL * scale, (
        f"residual {error:.3e} N*m at the returned equilibrium (torque scale {scale:.3e} N*m)"
    )
    q_max = float(np.max(np.abs(eq.q), initial=0.0))
    assert q_max < 0.5 * math.pi, f"joint angle {q_max:.3f} rad out of range"
    if case.conservative:
        H = np.asarray(eq.tangent)
        lam = np.linalg.eigvalsh(0.5 * (H + H.T))[0]
        assert lam > 0.0, f"unstable equilibrium returned: smallest eigenvalue {lam:.3e} N*m/rad"


# --------------------------------------------------------------------- (c) sensitivities
def resolve(chain, eq, tensions, loads) -> np.ndarray:
    """Joint angles of the perturbed problem, Newton from the equilibrium, tight tolerance."""
    return np.array(StaticsSolver(chain, tolerance=1e-13).solve(tensions, loads, q0=eq.q).q)


def derivative(f, x: float, step: float, lower: float = -np.inf, upper: float = np.inf):
    """Central difference of ``f`` at ``x``; second-order one-sided within [lower, upper]."""
    if x - step >= lower and x + step <= upper:
        return (f(x + step) - f(x - step)) / (2.0 * step)
    if x + 2.0 * step <= upper:
        return (-3.0 * f(x) + 4.0 * f(x + step) - f(x + 2.0 * step)) / (2.0 * step)
    return (3.0 * f(x) - 4.0 * f(x - step) + f(x - 2.0 * step)) / (2.0 * step)


def assert_matches_fd(analytic, numeric, step, what):
    """Error within FD_RTOL of the largest FD entry, or within the FD's own noise.

    The perturbed solves resolve q to about Q_RESOLUTION, so a difference quotient carries
    noise Q_RESOLUTION / step: entries that small (a load on the clamped base stub, a load of
    1e-270 N) cannot be checked relatively.
    """
    noise = Q_RESOLUTION / step
    error = float(np.max(np.abs(np.asarray(analytic) - numeric), initial=0.0))
    largest = float(np.max(np.abs(numeric), initial=0.0))
    assert error < max(FD_RTOL * largest, noise), (
        f"{what}: error {error:.2e} against finite differences, relative "
        f"{error / max(largest, 1e-300):.2e} (noise floor {noise:.1e})"
    )


@settings(max_examples=100, **PROPERTY_SETTINGS)
@given(case=cases(), probe=st.floats(0.0, 1.0))
def test_sensitivities_match_finite_differences(case, probe):
    describe(case)
    chain, eq = equilibrium_or_none(case)
    if eq is None:
        return
    L, ei = case.catheter.length, case.softest
    tensions, loads = list(case.tensions), list(case.loads)

    # dq/df of a dead force added at a probe point; unit: 1 N bends by about L^2 / EI rad.
    s_probe = probe * L
    note(f"probe arc length {s_probe!r}")
    step = FD_STEP * ei / L**2
    numeric = np.stack(
        [
            derivative(
                lambda f, i=i: resolve(
                    chain, eq, tensions, [*loads, PointLoad(s_probe, force=np.eye(3)[i] * f)]
                ),
                0.0,
                step,
            )
            for i in range(3)
        ],
        axis=-1,
    )
    assert_matches_fd(eq.force_sensitivity([s_probe])[0], numeric, step, "dq/df")

    # dq/dT; unit: 1 N bends by about r L / EI rad. Tensions stay >= 0 (one-sided at 0).
    for j, tendon in enumerate(case.catheter.tendons):

        def with_tension(value, j=j):
            changed = list(tensions)
            changed[j] = value
            return resolve(chain, eq, changed, loads)

        step = FD_STEP * ei / (tendon.offset * L)
        numeric = derivative(with_tension, tensions[j], step, lower=0.0)
        what = f"dq/dT of tendon {j}"
        assert_matches_fd(eq.tension_sensitivity()[:, j], numeric, step, what)

    # dq/ds of each dead load, the difference kept within the load's rigid link (the
    # derivative jumps at a joint: a point exactly at a joint belongs to the distal link).
    joints = np.append(chain.joint_arc_lengths, L)
    for i, load in enumerate(loads):
        if load.follower:
            continue
        link = int(chain.link_index(load.arc_length))
        lower = 0.0 if link < 0 else float(joints[link])
        upper = float(joints[link + 1])
        step = min(FD_STEP * L, 0.125 * (upper - lower))

        def with_arc_length(s, i=i, load=load):
            moved = list(loads)
            moved[i] = PointLoad(s, force=load.force, moment=load.moment)
            return resolve(chain, eq, tensions, moved)

        # The upper end of the link belongs to the next one: stay one step short of it.
        numeric = derivative(with_arc_length, load.arc_length, step, lower, upper - step)
        assert_matches_fd(eq.arc_length_sensitivity(i), numeric, step, f"dq/ds of load {i}")
