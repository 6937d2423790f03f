r"""The contact laws as equations in known states, and the states a step's answer implies.

:func:`state_solution` solves the condensed system of the contact step with each contact's law
as an equation in its state (off, sticking, sliding) and checks that the answer stays in those
states; :func:`classify` turns a step's answer into forces in the base frame and each
contact's next state and sliding direction. Used by :mod:`models.contact_step` and
:mod:`models.contact_qp`.
The ``step`` argument is the simulator's :class:`models.contact_step.ContactStep` (the obstacles,
the chain and the scales they read).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ._vectors import norm3 as _norm

if TYPE_CHECKING:
    from .contact_step import ContactStep

__all__ = ["classify", "state_solution"]


def state_solution(step: ContactStep, keys, states, A, linear, compliance, offset, pulling=None):  # noqa: ANN001, ANN202, PLR0913
    """Contact forces from the contact laws as equations in the given states, or None.

    Rows per contact (its frame: normal, t1, t2, t1 along a sliding friction force):
    off, f = 0; sticking, w = 0 (no gap, no slip but the wall's tangential compliance; a
    tissue's law on the normal); sliding,
    w_n = 0, f_t1 = mu lambda and w_t2 + c f_t2 = 0. ``w = A f + linear`` is the
    linearized gap and slip after the step. None when the system is singular or its
    answer leaves the states; ``pulling``, a list, then collects the contacts that would
    pull (if that is all that fails, they are all there).
    """
    m = len(keys)
    E = np.zeros((3 * m, 3 * m))
    h = np.zeros(3 * m)
    for j, key in enumerate(keys):
        r = slice(3 * j, 3 * j + 3)
        state = states[key]
        mu = step.environment.obstacles[key[1]].friction_coefficient
        if state == "off":
            E[r, r] = np.eye(3)
            continue
        E[3 * j] = A[3 * j]
        E[3 * j, 3 * j] += compliance[3 * j]
        h[3 * j] = -linear[3 * j] - offset[3 * j]
        if mu == 0.0:
            E[3 * j + 1, 3 * j + 1] = E[3 * j + 2, 3 * j + 2] = 1.0
        elif state == "stick":
            E[3 * j + 1 : 3 * j + 3] = A[3 * j + 1 : 3 * j + 3]
            E[3 * j + 1, 3 * j + 1] += step.stick_compliance
            E[3 * j + 2, 3 * j + 2] += step.stick_compliance
            h[3 * j + 1 : 3 * j + 3] = -linear[3 * j + 1 : 3 * j + 3]
        else:
            E[3 * j + 1, 3 * j + 1], E[3 * j + 1, 3 * j] = 1.0, -mu
            E[3 * j + 2] = A[3 * j + 2]
            E[3 * j + 2, 3 * j + 2] += compliance[3 * j + 2]
            h[3 * j + 2] = -linear[3 * j + 2]
    try:
        # np.linalg.cond(E) > 1e12 without its generic-norm overhead: the same SVD ratio.
        values = np.linalg.svd(E, compute_uv=False)
        largest, smallest = float(values[0]), float(values[-1])
        if smallest == 0.0 or largest / smallest > 1e12:
            return None
        f = np.linalg.solve(E, h)
    except np.linalg.LinAlgError:
        return None
    w = (A @ f + linear).tolist()
    values = f.tolist()  # Python floats: the same numbers, cheaper to compare one by one
    scale = max(float(np.abs(f[0::3]).max(initial=0.0)), step.force_scale)
    for j, key in enumerate(keys):
        mu = step.environment.obstacles[key[1]].friction_coefficient
        normal, t1, t2 = values[3 * j : 3 * j + 3]
        if states[key] == "off":
            if w[3 * j] < -1e-12 * step.catheter.length:
                return None  # it would close on the wall
            continue
        if normal < -1e-12 * scale:
            if pulling is None:
                return None
            pulling.append(key)  # it would pull
            continue
        if states[key] == "stick" and math.hypot(t1, t2) > mu * normal:
            return None  # it would leave the cone
        if states[key] == "slide" and w[3 * j + 1] > 1e-12 * step.catheter.length:
            return None  # it would slip along its friction, not against it
    return None if pulling else f


def classify(step: ContactStep, keys, frames, solution, slips, lam_hat, exact, directions):  # noqa: ANN001, ANN202, PLR0913
    """New forces (base frame) of a step's solution, and each contact's next state.

    A friction force on the bound with a slip slides, along the slip's opposite;
    anything else sticks. The bound is the QP's (mu times the last normal force), or,
    from the state equations (``exact``), mu times the new one: a sliding contact stays
    so while its slip goes against its friction.
    """
    sliding, states = directions["sliding"], directions["states"]
    new = {}
    floor = 1e-12 * max(float(solution[0::3].max(initial=0.0)), step.force_scale)
    for j, key in enumerate(keys):
        local = solution[3 * j : 3 * j + 3]
        # A normal force at rounding level (of the QP) is no contact.
        if local[0] > floor:
            new[key] = frames[j].T @ local
        mu = step.environment.obstacles[key[1]].friction_coefficient
        slip = frames[j, 1:].T @ slips[j, 1:]
        tangential = float(np.hypot(local[1], local[2]))
        bound = mu * (local[0] if exact else lam_hat[j])
        on_bound = mu > 0 and tangential >= bound * (1 - 1e-9) and local[0] > floor
        if on_bound and _norm(slip) > 1e-12 * step.chain.catheter.length:
            sliding[key] = -slip / _norm(slip)
        else:
            sliding.pop(key, None)
        if local[0] <= floor:
            states[key] = "off"
        else:
            states[key] = "slide" if key in sliding else "stick"
    return new
