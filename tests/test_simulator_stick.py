"""Two sticking contacts on an inextensible catheter: what decides how they share a load.

The PRB chain does not stretch, so two contacts that stick a few sample points apart on one
wall can carry any equal and opposite pair of axial friction forces without any change of
shape. The contact laws as written (no slip at either) leave that pair undecided; the
simulator's Newton iteration then moved it by the same amount at every step and never
converged, though the equilibrium held to 1e-16 N*m (a closed-loop vessel run, deep in the
arch, stopped on it). The wall's tangential compliance decides the pair.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from models.contact_laws import state_solution

DATA = Path(__file__).parent / "data" / "vessel_plant_inputs.npz"


def _two_sticking_contacts(compliance: float):
    """A condensed system whose two contacts' first tangents move as one (rank 5 of 6)."""
    rng = np.random.default_rng(3)
    # Rows: normal, t1 (axial), t2 of each contact; t1 of both is the same axial motion.
    T = np.zeros((6, 5))
    T[[0, 1, 2], [0, 1, 2]] = 1.0
    T[[3, 5], [3, 4]] = 1.0
    T[4, 1] = 1.0
    B = rng.standard_normal((5, 5))
    A = T @ (B @ B.T + 5 * np.eye(5)) @ T.T * 1e-3  # [m/N]
    target = np.array([0.3, 0.02, 0.0, 0.2, -0.01, 0.01])  # [N]: inside mu = 0.5 cones
    linear = -A @ target
    wall = SimpleNamespace(friction_coefficient=0.5)
    step = SimpleNamespace(
        environment=SimpleNamespace(obstacles=[wall]),
        force_scale=1e-3,
        catheter=SimpleNamespace(length=0.05),
        stick_compliance=compliance,
    )
    keys = [(10, 0), (12, 0)]
    states = {key: "stick" for key in keys}
    zeros = np.zeros(6)
    return step, keys, states, A, linear, zeros, target


def test_without_compliance_the_axial_pair_is_undecided():
    step, keys, states, A, linear, zeros, _ = _two_sticking_contacts(0.0)
    assert np.linalg.matrix_rank(A) == 5
    assert state_solution(step, keys, states, A, linear, zeros, zeros) is None


def test_the_tangential_compliance_decides_it_and_keeps_the_laws():
    compliance = 1e-7 * 2.0  # [m/N]: as the simulator's, 1e-7 of L^3 / EI of about 2 m/N
    step, keys, states, A, linear, zeros, target = _two_sticking_contacts(compliance)
    f = state_solution(step, keys, states, A, linear, zeros, zeros)
    assert f is not None
    # The normal rows and the decided pair hold: no gap, slip = -compliance * friction.
    w = A @ f + linear
    assert np.allclose(w[[0, 3]], 0.0, atol=1e-15)
    tangents = [1, 2, 4, 5]
    assert np.allclose(w[tangents], -compliance * f[tangents], atol=1e-15)
    # The shape-changing part of the answer is the target's: only the undecided pair, the
    # difference of the two axial forces, is the compliance's, and it shares the load evenly.
    assert np.allclose(f[[0, 2, 3, 5]], target[[0, 2, 3, 5]], atol=1e-6)
    assert f[1] + f[4] == pytest.approx(target[1] + target[4], abs=1e-6)
    assert f[1] == pytest.approx(f[4], abs=1e-9)


@pytest.mark.slow
def test_the_vessel_run_that_stalled_on_two_sticking_contacts_converges():
    """The plant's inputs of a closed-loop vessel run (seed 0, 828 steps): every step converges.

    Before the compliance, step 828 (8.27 s, tendon 0 at 3.97 N, two sticking contacts on the
    inner wall of the arch two sample points apart) reached the iteration limit. With the
    compliance (and 100 iterations per call, which took some earlier steps along another
    path than the recorded run's sub-steps) the replay reaches that step with the same pair
    of neighbouring contacts, now sliding: the sticking pair itself is the unit test's above.
    """
    from observer.control import setups

    data = np.load(DATA)
    simulator = setups.vessel_navigation(duration=0.01).simulator
    for tensions, insertion, roll in zip(
        data["tensions"], data["insertions"], data["rolls"], strict=True
    ):
        state = simulator.solve(tensions, insertion=float(insertion), roll=float(roll))
        assert state.converged
    # The body's patch on the wall of the arch: two neighbouring sample points (0.28 mm).
    places = sorted(c.arc_length for c in state.contacts)
    assert len(places) == 2 and places[1] - places[0] < 1e-3, places
