"""The source papers' methods (observer.baselines): accuracy on their own setting, bad inputs.

Data come from the independent Cosserat rod of tests/references.py (not the baselines' models),
read through the simulated sensors of tests/scenarios.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from models import presets
from observer import InputError
from observer.baselines import KhanEstimator, MethodLimitError
from tests import scenarios

KHAN_CONTACTS = (
    (0.15, np.array([0.0, -0.08, 0.0])),
    (0.26, np.array([0.05, 0.04, 0.0])),
    (0.34, np.array([-0.03, 0.0, -0.005])),
)


def _lateral_errors(frame, forces) -> np.ndarray:  # noqa: ANN001
    return np.array(
        [
            np.linalg.norm(scenarios.lateral(f_hat - f, t))
            for (_, f), t, f_hat in zip(frame.contacts, frame.tangents, forces, strict=True)
        ]
    )


# ------------------------------------------------------------------------------------ Khan
@pytest.mark.parametrize("noise", [False, True])
def test_khan_known_contacts_on_the_340mm_catheter(rng, noise) -> None:
    """Three known contacts, FBG shape: lateral error within the paper's 0.03 N RMSE.

    Noise-free, what is left is the PRB chain's discretization (10.6 mm links) and reading
    the joint angles off interpolated curvature: a few mN. With the FBG noise (0.05 1/m per
    grating) the torque noise adds about as much again; 30 mN is the paper's figure.
    """
    catheter = presets.khan()
    estimator = KhanEstimator(catheter)
    frame = scenarios.simulate(
        catheter, [], list(KHAN_CONTACTS), rng, positions=False, curvatures=True, noise=noise
    )
    shape = frame.shape
    estimate = estimator.estimate(
        shape.curvature_arc_lengths, shape.curvatures, [s for s, _ in KHAN_CONTACTS]
    )
    errors = _lateral_errors(frame, estimate.forces)
    bound = 0.03 if noise else 0.01  # [N]
    assert np.max(errors) < bound, errors


def test_khan_bad_inputs() -> None:
    catheter = presets.khan()
    estimator = KhanEstimator(catheter)
    s = np.linspace(0.01, 0.33, 32)
    u = np.zeros((32, 2))
    with pytest.raises(InputError, match="shape"):
        estimator.estimate(s, u[:, :1], [0.34])
    u_nan = u.copy()
    u_nan[3, 1] = np.nan
    with pytest.raises(InputError, match="finite"):
        estimator.estimate(s, u_nan, [0.34])
    with pytest.raises(InputError, match="increasing"):
        estimator.estimate(s[::-1], u, [0.34])
    with pytest.raises(InputError, match="increasing"):
        estimator.estimate(s, u, [0.5])
    with pytest.raises(MethodLimitError, match="known"):
        estimator.estimate(s, u, [])
    with pytest.raises(MethodLimitError, match="passive"):
        KhanEstimator(presets.yaftian())
    with pytest.raises(InputError, match="damping"):
        KhanEstimator(catheter, damping=-1.0)
