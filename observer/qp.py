"""Small dense QPs through qpsolvers, with a backend chosen by measurement.

The observer's QPs have a handful to a few tens of variables and a dense Hessian; active-set
solvers win there (``benchmarks/observer.py`` prints the comparison). ``DEFAULT_SOLVERS`` lists
the preference order measured on such problems; the first installed one is the default.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .exceptions import InputError, MissingDependencyError

__all__ = ["DEFAULT_SOLVERS", "QPResult", "QPSolver"]

#: Preference order (fastest first on the observer's small dense QPs, see the benchmark).
DEFAULT_SOLVERS = ("daqp", "quadprog", "proxqp", "osqp")

#: pip requirement that brings each backend.
_PIP = {
    "daqp": "daqp",
    "quadprog": "quadprog",
    "proxqp": "proxsuite",
    "osqp": "osqp",
    "clarabel": "clarabel",
    "cvxopt": "cvxopt",
    "ecos": "ecos",
    "highs": "highspy",
    "piqp": "piqp",
    "scs": "scs",
    "qpalm": "qpalm",
    "qpoases": "qpoases",
    "gurobi": "gurobipy",
    "mosek": "mosek",
}


@dataclass
class QPResult:
    """Outcome of one QP solve.

    Attributes:
        x: Solution, or ``None`` if the solver failed.
        ok: Whether the solver reported success.
    """

    x: np.ndarray | None
    ok: bool


class QPSolver:
    """A qpsolvers backend, validated once.

    Args:
        name: qpsolvers name (``"daqp"``, ``"osqp"``, ``"proxqp"``, ``"quadprog"``, ...);
            ``None`` picks the first installed of :data:`DEFAULT_SOLVERS`.

    Raises:
        InputError: If the name is unknown to qpsolvers.
        MissingDependencyError: If the backend is not installed (the message names the pip
            package to install).
    """

    def __init__(self, name: str | None = None) -> None:
        import qpsolvers

        available = list(qpsolvers.available_solvers)
        if name is None:
            name = next((s for s in DEFAULT_SOLVERS if s in available), None)
            if name is None:
                raise MissingDependencyError(
                    'no QP backend installed: pip install "qpsolvers[osqp]" (or daqp)'
                )
        if name not in _PIP and name not in available:
            raise InputError(f"qp_solver: unknown backend {name!r}; installed: {available}")
        if name not in available:
            raise MissingDependencyError(
                f"qp_solver {name!r} is not installed: pip install {_PIP.get(name, name)} "
                f'(or pip install "qpsolvers[{name}]"); installed: {available}'
            )
        self.name = name
        self._solve_qp = qpsolvers.solve_qp
        # OSQP is a first-order method: ask for tight tolerances so that noise-free data
        # reproduce the truth; active-set and interior-point backends are exact anyway. A
        # tip's cap bounds its axial force on one side only, and a direction the data hardly
        # see then takes ADMM 1e5 iterations (tens of ms) to settle: allow them.
        self._options: dict[str, Any] = (
            {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 200000} if name == "osqp" else {}
        )

    def solve(
        self,
        P: np.ndarray,
        q: np.ndarray,
        G: np.ndarray | None = None,
        h: np.ndarray | None = None,
        lb: np.ndarray | None = None,
        ub: np.ndarray | None = None,
    ) -> QPResult:
        """Minimize ``x^T P x / 2 + q^T x`` subject to ``G x <= h`` and ``lb <= x <= ub``."""
        if G is not None and len(G) == 0:
            G, h = None, None
        try:
            x = self._solve_qp(P, q, G, h, lb=lb, ub=ub, solver=self.name, **self._options)
        except Exception:  # noqa: BLE001 - any backend failure is reported as a failed solve
            return QPResult(None, False)
        if x is None or not np.all(np.isfinite(x)):
            return QPResult(None, False)
        return QPResult(np.asarray(x, dtype=float), True)
