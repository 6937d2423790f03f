"""The Newton matrix of one iterate of the contact simulation, factorized once, shared.

The simulator's Newton step needs a factorization of the equilibrium tangent (shifted, or its
symmetric part, when the contact QP is not convex), and a converged state's stability test
needs the same matrix again. :class:`NewtonMatrix` assembles the dense matrix once per iterate
(below :data:`models.tangent.DENSE_LIMIT` coordinates; the structured O(n) factorization
beyond) and factorizes a symmetric one by Cholesky, which costs half an LU and, when it
succeeds on the unshifted matrix, already tells that the matrix is positive definite (the
stability test without contacts).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg.lapack

from .tangent import DENSE_LIMIT, StructuredTangent, TangentFactor
from .tangent import _CholeskyFactor as _Cholesky
from .tangent import _DenseFactor as _LU

__all__ = ["NewtonMatrix"]


class NewtonMatrix:
    """A tangent's factorizations for the Newton step, and its dense form for stability.

    Args:
        tangent: The tangent of the free coordinates.

    Attributes:
        tangent: The tangent.
        dense: Its dense matrix, or None beyond :data:`models.tangent.DENSE_LIMIT`.
        positive_definite: True once a Cholesky factorization of the unshifted symmetric
            tangent succeeded, False once it failed, None if not tried.
        definite_with_margin: Whether the symmetric part less 1e-12 of its largest diagonal
            entry is positive definite (the stability test's quick accept,
            :meth:`models.contact_step.ContactStep.unstable`); None if not tried.
    """

    def __init__(self, tangent: StructuredTangent) -> None:
        self.tangent = tangent
        self.dense = tangent.dense() if tangent.size <= DENSE_LIMIT else None
        self.positive_definite: bool | None = None
        self.definite_with_margin: bool | None = None
        self._symmetric_part: np.ndarray | None = None

    def symmetric_dense(self) -> np.ndarray:
        """:math:`(H + H^T) / 2`, dense (kept)."""
        assert self.dense is not None
        if self._symmetric_part is None:
            symmetric = self.dense + self.dense.T
            symmetric *= 0.5  # in place: the same numbers as 0.5 * (H + H^T), one array fewer
            self._symmetric_part = symmetric
        return self._symmetric_part

    def factor(self, shift: float = 0.0, symmetric_part: bool = False) -> TangentFactor:
        """Factorization of the tangent (or its symmetric part) plus a shift.

        Args:
            shift: Added to the diagonal, relative to its largest entry [-].
            symmetric_part: Factorize :math:`(H + H^T) / 2` instead of :math:`H`.

        Raises:
            numpy.linalg.LinAlgError: If the matrix is singular.
        """
        tangent = self.tangent
        if self.dense is None:
            structured = tangent.symmetric_part() if symmetric_part else tangent
            return structured.shifted(shift).factor() if shift else structured.factor()
        symmetric = tangent.symmetric or symmetric_part
        matrix = self.dense
        if symmetric_part and not tangent.symmetric:
            matrix = self.symmetric_dense()
        if not shift and tangent.symmetric:
            # The symmetric tangent less 1e-12 of its scale: when positive definite, its
            # Cholesky factor serves the Newton step (a relative change of 1e-12 of the
            # matrix, not of the residual) and is the stability test's quick accept.
            shifted = self.symmetric_dense().copy()
            diagonal = shifted.reshape(-1)[:: len(shifted) + 1]  # a view of the diagonal
            shifted.reshape(-1)[:: len(shifted) + 1] = diagonal - 1e-12 * float(
                np.max(np.abs(diagonal), initial=1e-300)
            )
            # Its transpose is the same matrix (the symmetric part is symmetric to the bit) laid
            # out in Fortran order: factorized in place, without LAPACK's wrapper copying it.
            cholesky, info = scipy.linalg.lapack.dpotrf(shifted.T, lower=1, clean=0, overwrite_a=1)
            self.definite_with_margin = info == 0
            if info == 0:
                self.positive_definite = True
                return _Cholesky(cholesky)
        if shift:
            scale = float(np.max(np.abs(np.diagonal(matrix)), initial=0.0))
            matrix = matrix + shift * scale * np.eye(len(matrix))
        if symmetric:
            cholesky, info = scipy.linalg.lapack.dpotrf(matrix, lower=1, clean=0)
            if not shift and tangent.symmetric:
                self.positive_definite = info == 0
            if info == 0:
                return _Cholesky(cholesky)
        return _LU(matrix)
