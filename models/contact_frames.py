r"""Contact frames of one iteration of the contact simulation, and the laws' own terms.

Per candidate contact: its frame (rows: the obstacle's normal, then two tangents, the first
along its friction force or slip, blended with the last one used), the current force and the
gap and slip since its stick point in that frame, and the normal force of the last iterate
(:func:`local_frames`); then the compliance and offset the contact laws add to the condensed
system (:func:`law_terms`: a tissue's linearized law, a sliding friction force's turning).
Used by :mod:`models.contact_step` and :mod:`models.contact_qp`.
The ``step`` argument is the simulator's :class:`models.contact_step.ContactStep` (the obstacles,
the chain and the scales they read).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ._vectors import cross3 as _cross3
from ._vectors import norm3 as _norm

if TYPE_CHECKING:
    from .contact_step import ContactStep

__all__ = ["law_terms", "local_frames", "tangent_basis"]


def tangent_basis(key, normal, force, point, anchors, directions) -> tuple:  # noqa: ANN001
    """Two tangents at a contact, the first along its friction force (or slip) if any.

    The first tangent is half-way between the last one used and the current friction
    direction: the polygon's edge follows the friction direction without flipping between
    two of its vertices (a two-cycle of the fixed point when the catheter is much stiffer
    in one tangent direction than in the other).
    """
    direction = force - (normal @ force) * normal
    if _norm(direction) <= 1e-12 * max((_norm(force)), 1e-300):
        slip = point - anchors[key] if key in anchors else np.zeros(3)
        direction = slip - (normal @ slip) * normal
    if _norm(direction) <= 1e-15:
        axis = np.eye(3)[int(np.argmin(np.abs(normal)))]
        direction = axis - (normal @ axis) * normal
    direction = direction / _norm(direction)
    last = directions.get(key)
    if last is not None:
        blend = last + direction - ((last + direction) @ normal) * normal
        if _norm(blend) > 1e-12:
            direction = blend / _norm(blend)
    directions[key] = direction
    return direction, _cross3(normal, direction)


def local_frames(keys, geometry, forces, anchors, directions):  # noqa: ANN001, ANN202, PLR0913
    """Contact frames (rows: normal, t1, t2), current forces, gaps and slips, bounds.

    Returns:
        frames (m, 3, 3); the current forces in them and the gaps and slips since the
        stick points (3m,) [N], [m]; the normal forces of the last iterate, >= 0 (m,) [N].
    """
    m = len(keys)
    frames = np.empty((m, 3, 3))  # rows: normal, t1, t2 (world)
    current = np.zeros(3 * m)
    slack = np.zeros(3 * m)  # w0: gap and slip since the stick point
    lam_hat = np.zeros(m)
    sliding = directions.setdefault("sliding", {})
    zero = np.zeros(3)
    for j, key in enumerate(keys):
        point, gap, normal = geometry[key]
        force = forces.get(key, zero)
        if key in sliding:  # the friction direction found at the last iteration
            t1 = sliding[key] - (sliding[key] @ normal) * normal
            t1 /= _norm(t1)
            t2 = _cross3(normal, t1)
        else:
            t1, t2 = tangent_basis(key, normal, force, point, anchors, directions)
        frames[j] = (normal, t1, t2)
        current[3 * j : 3 * j + 3] = frames[j] @ force
        lam_hat[j] = max(current[3 * j], 0.0)
        slip = point - anchors[key] if key in anchors else zero
        slack[3 * j : 3 * j + 3] = (gap, t1 @ slip, t2 @ slip)
    return frames, current, slack, lam_hat


def law_terms(step: ContactStep, keys, geometry, slack, lam_hat, sliding):  # noqa: ANN001, ANN202, PLR0913
    r"""The contact laws' own terms: compliance and offset, (3m,) each [m/N], [m].

    A tissue's linearized law on the normal (compliance 1/k, offset depth - F/k); on t2 of
    a sliding contact, the rotation of its friction direction with the slip s,
    :math:`f_{t2} = -\mu \lambda w_{t2} / |s|` (a compliance :math:`|s| / (\mu \lambda)`);
    on both tangents of a sticking contact, the wall's tangential compliance
    ``step.stick_compliance``: the catheter is inextensible, so two sticking contacts a few
    sample points apart carry equal and opposite axial forces that nothing else decides (the
    Newton iteration would move them by the same amount at every step, never converging).
    """
    m = len(keys)
    compliance = np.zeros(3 * m)
    offset = np.zeros(3 * m)
    for j, key in enumerate(keys):
        obstacle = step.environment.obstacles[key[1]]
        if obstacle.tissue is not None:
            depth = max(-geometry[key][1], 0.0)
            stiffness = float(obstacle.tissue.stiffness(np.array([max(depth, 1e-12)]))[0])
            law = float(obstacle.tissue.force(np.array([depth]))[0])
            compliance[3 * j] = 1.0 / stiffness
            offset[3 * j] = depth - law / stiffness if depth > 0.0 else 0.0
        mu = obstacle.friction_coefficient
        if mu == 0.0 or lam_hat[j] <= 0.0:
            continue
        if key not in sliding:
            compliance[3 * j + 1 : 3 * j + 3] = step.stick_compliance
            continue
        slip_norm = float(np.hypot(slack[3 * j + 1], slack[3 * j + 2]))
        if slip_norm > 0.0:
            compliance[3 * j + 2] = slip_norm / (mu * lam_hat[j])
    return compliance, offset
