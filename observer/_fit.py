"""The Gauss-Newton fit record and the parameter vector shared by the observer's fits."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from models import Configuration, TangentFactor

from .measurement import MeasurementModel

#: Smallest lateral force that scales the axial-force prior [N] (a new contact's force may
#: start near zero; the prior's standard deviation must not).
AXIAL_PRIOR_FLOOR = 1e-3


@dataclass
class State:
    """Streaming state: the previous fit, used as the warm start."""

    q: np.ndarray
    tensions: np.ndarray
    arc_lengths: list[float] = field(default_factory=list)
    forces: list[np.ndarray] = field(default_factory=list)


@dataclass
class Fit:
    """A converged (or not) Gauss-Newton fit for a fixed set of contacts."""

    q: np.ndarray
    tensions: np.ndarray
    arc_lengths: list[float]
    forces: list[np.ndarray]
    chi_square: float
    normal_matrix: np.ndarray
    converged: bool
    iterations: int
    failed: bool = False
    search_incomplete: bool = False
    refinement_failure: str = ""
    # For contact proposals: linearization at the solution.
    factor: TangentFactor | None = None  # of the tangent at q
    jacobian: np.ndarray | None = None  # measurement Jacobian C (m, nv)
    residual: np.ndarray | None = None  # weighted measurement residual (m,)
    sensitivity: np.ndarray | None = None  # S (m + nt, p), tension prior rows last
    augmented_residual: np.ndarray | None = None
    configuration: Configuration | None = None
    linearization: dict | None = None  # the geometry at the solution
    positions: np.ndarray | None = None  # contact positions (n_c, 3), cached [m]
    tangents: np.ndarray | None = None  # backbone tangents at the contacts (n_c, 3)
    covariance: np.ndarray | None = None  # inverse of normal_matrix, once computed
    axial_ratios: list | None = None  # per contact (axial/lateral, its variance), once computed


@dataclass
class Context:
    """Per-frame inputs shared by the fits of one estimate."""

    model: MeasurementModel
    tensions: np.ndarray
    tension_std: np.ndarray


def pack(forces, arc_lengths, tensions) -> np.ndarray:  # noqa: ANN001
    """Parameter vector (f_1, s_1, ..., f_n, s_n, T)."""
    parts = [np.append(f, s) for f, s in zip(forces, arc_lengths, strict=True)]
    return np.concatenate([*parts, tensions])


def unpack(theta: np.ndarray, n_contacts: int) -> tuple[list, list, np.ndarray]:
    """Forces, arc lengths and tensions of a parameter vector (see :func:`pack`)."""
    blocks = theta[: 4 * n_contacts].reshape(n_contacts, 4)
    return list(blocks[:, :3].copy()), [float(x) for x in blocks[:, 3]], theta[4 * n_contacts :]


def bounded(cache: dict, key, value, size: int = 32) -> dict:  # noqa: ANN001
    """``cache`` with ``key: value`` added, the oldest entry dropped beyond ``size``."""
    cache[key] = value
    while len(cache) > size:
        cache.pop(next(iter(cache)))
    return cache
