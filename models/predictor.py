r"""Start of a quasi-static step extrapolated from the last states (the simulator's predictor).

A stream of quasi-static steps (a tension ramp, an obstacle moving along a line, an insertion)
moves its drive :math:`d` (inputs, loads, obstacle poses as one vector) along one direction.
Along that line the state is a smooth function of one parameter :math:`s` (between stick-slip
changes), so the states :math:`x_0, x_1, x_2` at the last drives (latest first) extrapolate to
the next drive by the Lagrange polynomial through them:

.. math::

    x(s) \approx \sum_i w_i x_i, \qquad w_i = \prod_{j \ne i} \frac{s - s_j}{s_i - s_j},

with :math:`s_0 = 0`, :math:`s_1 = -1` and the next drive at :math:`s = a`, where
:math:`d - d_0 = a (d_0 - d_1)`. Two states give the secant (an error of second order in the
step instead of first), three the parabola (third order), four the cubic (fourth order).
Newton then starts that much closer: one or two iterations fewer. Any drive off that line, or
backwards (a load that reverses, where friction makes the path matter), gets no prediction.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["extrapolation_weights"]

#: Largest step ahead, in units of the last step [-]: beyond it extrapolation is a guess.
_AHEAD = 2.0
#: Range of the ratio of an earlier step to the last one for the parabola and the cubic [-] (their
#: weights stay moderate).
_STEP_RATIO = (0.5, 2.0)
#: Largest component of a drive change off the line, relative to the change [-] (rounding).
_COLLINEAR = 1e-9


def _along(change: np.ndarray, direction: np.ndarray) -> float | None:
    """Ratio a with ``change = a * direction`` (to rounding), or None off the line."""
    squared = float(direction @ direction)
    if squared == 0.0:
        return None
    ratio = float(change @ direction) / squared
    off = float(np.abs(change - ratio * direction).max(initial=0.0))
    if off > _COLLINEAR * float(np.abs(change).max(initial=0.0)):
        return None
    return ratio


def extrapolation_weights(drives: Sequence[np.ndarray], target: np.ndarray) -> np.ndarray | None:
    """Weights of the last states that extrapolate them to the drive ``target``.

    Args:
        drives: Drives of the last states, latest first (one to four), each (n,).
        target: Drive of the next state, (n,).

    Returns:
        Weights, summing to 1, for the first two to four states in the order of ``drives``
        (a state joins while its step to the next is on the line, within the step ratio of
        the last one); None when the target is not ahead on the line through the last two
        drives (or their shapes differ).
    """
    if len(drives) < 2 or any(np.shape(d) != np.shape(target) for d in drives):
        return None
    last = drives[0] - drives[1]
    ahead = _along(target - drives[0], last)
    if ahead is None or not 0.0 < ahead <= _AHEAD:
        return None
    nodes = [0.0, -1.0]
    for later, earlier in zip(drives[1:4], drives[2:4]):
        before = _along(later - earlier, last)
        if before is None or not _STEP_RATIO[0] <= before <= _STEP_RATIO[1]:
            break
        nodes.append(nodes[-1] - before)
    weights = np.ones(len(nodes))
    for i, node in enumerate(nodes):
        for j, other in enumerate(nodes):
            if j != i:
                weights[i] *= (ahead - other) / (node - other)
    return weights
