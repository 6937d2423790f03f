r"""The equilibrium tangent of a serial chain as a block-semiseparable matrix, factorized in O(n).

The tangent :math:`H = \partial r / \partial q` of the PRB statics couples every joint with
every other one (a load on the tip stiffens all joints proximal to it), but the coupling has
low rank across the chain: for joint blocks :math:`k > i` (block = the coordinates of one
elastic joint)

.. math::

    H_{ki} = U_k V_i^T, \qquad H_{ik} = W_i Z_k^T,

with generators of a few columns per coordinate (the loads' distal force and moment sums, the
joint axes, and one column per tendon for channel friction), plus dense diagonal blocks
:math:`D_k`. A block LU without pivoting across blocks then costs O(n):
after eliminating the blocks before :math:`k`, the trailing matrix is the original minus
:math:`U_m S_k Z_j^T`, with one small matrix :math:`S_k` carried along,

.. math::

    P_k = D_k - U_k S_k Z_k^T, \quad G_k = V_k^T - S_k Z_k^T, \quad E_k = W_k - U_k S_k,
    \quad S_{k+1} = S_k + G_k P_k^{-1} E_k .

For a symmetric :math:`H` this is the block :math:`L P L^T` factorization, so by Sylvester's law
of inertia :math:`H` is positive definite exactly when every pivot block :math:`P_k` is: the
stability test of an equilibrium in O(n), without a dense eigenvalue problem.

For small chains a dense LAPACK factorization is faster than the Python loop over blocks;
:meth:`StructuredTangent.factor` picks by size and both agree (tested).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cache

import numpy as np
import scipy.linalg.lapack

__all__ = ["DENSE_LIMIT", "StructuredTangent", "TangentFactor"]

try:  # np.linalg.inv's ufunc: its Python wrapper costs more than inverting a 3x3 block
    from numpy.linalg._umath_linalg import inv as _inverse_ufunc

    def _inverse(matrix: np.ndarray, out: np.ndarray) -> None:
        _inverse_ufunc(matrix, out=out, signature="d->d")

except ImportError:  # pragma: no cover - numpy without the private module

    def _inverse(matrix: np.ndarray, out: np.ndarray) -> None:
        try:
            out[...] = np.linalg.inv(matrix)
        except np.linalg.LinAlgError:
            out[...] = np.nan


#: Largest number of coordinates factorized densely: below it one LAPACK LU beats the O(n)
#: Python loop over joint blocks (measured by ``benchmarks/statics.py``: about 300 coordinates
#: on one core).
DENSE_LIMIT = 300


@dataclass(frozen=True)
class StructuredTangent:
    """Block-semiseparable square matrix of ``n`` blocks of size ``d``.

    Attributes:
        blocks: Diagonal blocks :math:`D_k`, (n, d, d).
        lower_left: :math:`U`, (n, d, r_l): entries below the diagonal blocks are
            ``lower_left[k] @ lower_right[i].T`` for block k > i.
        lower_right: :math:`V`, (n, d, r_l).
        upper_left: :math:`W`, (n, d, r_u): entries above are ``upper_left[i] @
            upper_right[k].T`` for block i < k.
        upper_right: :math:`Z`, (n, d, r_u).
        symmetric: Whether the matrix is symmetric (the producer knows: conservative loads).
    """

    blocks: np.ndarray
    lower_left: np.ndarray
    lower_right: np.ndarray
    upper_left: np.ndarray
    upper_right: np.ndarray
    symmetric: bool = False

    @property
    def size(self) -> int:
        """Number of rows (= columns)."""
        return self.blocks.shape[0] * self.blocks.shape[1]

    def dense(self) -> np.ndarray:
        """The full matrix, (size, size). O(n^2) memory: for inspection and small chains."""
        n, d, _ = self.blocks.shape
        _, above = _block_triangles(n, d)
        # The lower generators' product everywhere, then the upper one (or zero) above the
        # diagonal blocks and the blocks themselves: masked copies, not boolean indexing.
        if self.lower_left.shape[2]:
            U = self.lower_left.reshape(n * d, -1)
            V = self.lower_right.reshape(n * d, -1)
            out = U @ V.T
        else:
            out = np.zeros((n * d, n * d))
        if self.upper_left.shape[2]:
            W = self.upper_left.reshape(n * d, -1)
            Z = self.upper_right.reshape(n * d, -1)
            np.copyto(out, W @ Z.T, where=above)
        elif self.lower_left.shape[2]:
            np.copyto(out, 0.0, where=above)
        index = np.arange(n)
        out.reshape(n, d, n, d)[index, :, index, :] = self.blocks
        return out

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """:math:`H x` in O(n), for x (size,) or (size, k)."""
        n, d, _ = self.blocks.shape
        X = np.asarray(x, dtype=float).reshape(n, d, -1)
        out = np.einsum("kab,kbc->kac", self.blocks, X)
        U, V, W, Z = self.lower_left, self.lower_right, self.upper_left, self.upper_right
        if U.shape[2]:
            # Exclusive prefix sums of V^T x over the blocks before k.
            contributions = np.einsum("kar,kac->krc", V, X)
            prefix = np.cumsum(contributions, axis=0) - contributions
            out += np.einsum("kar,krc->kac", U, prefix)
        if W.shape[2]:
            contributions = np.einsum("kar,kac->krc", Z, X)
            suffix = np.cumsum(contributions[::-1], axis=0)[::-1] - contributions
            out += np.einsum("kar,krc->kac", W, suffix)
        return out.reshape(np.shape(x))

    def trailing(self, first_block: int) -> StructuredTangent:
        """The trailing principal submatrix from joint block ``first_block`` on (same form)."""
        k = int(first_block)
        return StructuredTangent(
            self.blocks[k:],
            self.lower_left[k:],
            self.lower_right[k:],
            self.upper_left[k:],
            self.upper_right[k:],
            self.symmetric,
        )

    def shifted(self, relative: float) -> StructuredTangent:
        """The matrix plus ``relative`` times its largest diagonal entry times the identity."""
        diagonal = np.diagonal(self.blocks, axis1=1, axis2=2)
        shift = float(relative) * float(np.max(np.abs(diagonal), initial=0.0))
        blocks = self.blocks + shift * np.eye(self.blocks.shape[1])
        return replace(self, blocks=blocks)

    def transpose(self) -> StructuredTangent:
        """:math:`H^T` in the same form (lower and upper generators swap roles)."""
        return StructuredTangent(
            self.blocks.transpose(0, 2, 1),
            self.upper_right,
            self.upper_left,
            self.lower_right,
            self.lower_left,
            self.symmetric,
        )

    def symmetric_part(self) -> StructuredTangent:
        r""":math:`(H + H^T)/2` in the same form (generators side by side, halved)."""
        U, V, W, Z = self.lower_left, self.lower_right, self.upper_left, self.upper_right
        blocks = 0.5 * (self.blocks + self.blocks.transpose(0, 2, 1))
        # Below: (U_k V_i^T + (W_i Z_k^T)^T) / 2 = [U_k, Z_k] [V_i, W_i]^T / 2; above mirrored.
        lower_left = np.concatenate([U, Z], axis=2)
        lower_right = 0.5 * np.concatenate([V, W], axis=2)
        upper_left = np.concatenate([W, V], axis=2)
        upper_right = 0.5 * np.concatenate([Z, U], axis=2)
        return StructuredTangent(blocks, lower_left, lower_right, upper_left, upper_right, True)

    def factor(self, structured: bool | None = None) -> TangentFactor:
        """Factorize for solves; dense LAPACK below :data:`DENSE_LIMIT` coordinates.

        Args:
            structured: Force the O(n) block factorization (True) or the dense one (False).

        Raises:
            numpy.linalg.LinAlgError: If the matrix (or a pivot block) is singular.
        """
        if structured is None:
            structured = self.size > DENSE_LIMIT
        if structured:
            return _BlockFactor(self)
        return _DenseFactor(self.dense())

    def factor_checked(self, structured: bool | None = None) -> tuple[TangentFactor, bool]:
        """Factorize, and tell whether the symmetric part is positive definite.

        The stability test of an equilibrium: its tangent's symmetric part must be positive
        definite. For a symmetric matrix one factorization (Cholesky, or the block
        :math:`L P L^T`) answers both.

        Raises:
            numpy.linalg.LinAlgError: If the matrix is singular.
        """
        if structured is None:
            structured = self.size > DENSE_LIMIT
        if not structured:
            matrix = self.dense()
            if self.symmetric:
                cholesky, info = scipy.linalg.lapack.dpotrf(matrix, lower=1, clean=0)
                if info == 0:
                    return _CholeskyFactor(cholesky), True
                return _DenseFactor(matrix), False
            _, info = scipy.linalg.lapack.dpotrf(0.5 * (matrix + matrix.T), lower=1, clean=0)
            return _DenseFactor(matrix), info == 0
        factor = _BlockFactor(self)
        if self.symmetric:
            return factor, factor.pivots_positive_definite()
        try:
            stable = _BlockFactor(self.symmetric_part()).pivots_positive_definite()
        except np.linalg.LinAlgError:
            stable = False
        return factor, stable


@cache
def _block_triangles(n: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the entries below and above the diagonal blocks of an (n d, n d) matrix."""
    block = np.repeat(np.arange(n), d)
    below = block[:, None] > block[None, :]
    above = block[:, None] < block[None, :]
    below.setflags(write=False)
    above.setflags(write=False)
    return below, above


class TangentFactor:
    """A factorization of a tangent, for solves with it or its transpose."""

    def solve(self, rhs: np.ndarray, transpose: bool = False) -> np.ndarray:
        """Solve :math:`H x = rhs` (or :math:`H^T x = rhs`) for rhs (size,) or (size, k)."""
        raise NotImplementedError


class _DenseFactor(TangentFactor):
    def __init__(self, matrix: np.ndarray) -> None:
        lu, piv, info = scipy.linalg.lapack.dgetrf(matrix)
        if info != 0:
            raise np.linalg.LinAlgError(f"singular tangent (getrf info {info})")
        self._lu, self._piv = lu, piv

    def solve(self, rhs: np.ndarray, transpose: bool = False) -> np.ndarray:
        x, info = scipy.linalg.lapack.dgetrs(self._lu, self._piv, rhs, trans=int(transpose))
        if info != 0:
            raise np.linalg.LinAlgError(f"getrs failed (info {info})")
        return x


class _CholeskyFactor(TangentFactor):
    def __init__(self, cholesky: np.ndarray) -> None:
        self._cholesky = cholesky

    def solve(self, rhs: np.ndarray, transpose: bool = False) -> np.ndarray:  # noqa: ARG002
        x, info = scipy.linalg.lapack.dpotrs(self._cholesky, rhs, lower=1)  # H^T = H
        if info != 0:
            raise np.linalg.LinAlgError(f"potrs failed (info {info})")
        return x


class _BlockFactor(TangentFactor):
    """The O(n) block LU of the module docstring."""

    def __init__(self, tangent: StructuredTangent) -> None:
        D, U, V = tangent.blocks, tangent.lower_left, tangent.lower_right
        W, Z = tangent.upper_left, tangent.upper_right
        self._tangent = tangent
        self._transposed: _BlockFactor | None = None
        n, d, _ = D.shape
        rl, ru = U.shape[2], W.shape[2]
        self._U, self._Z = U, Z
        self._forward: list[tuple[int, np.ndarray]] | None = None
        self._backward: list[tuple[int, np.ndarray]] | None = None
        self._pivot_inverses = np.empty((n, d, d))
        self._PE = np.empty((n, d, ru))  # P_k^{-1} E_k
        # One product serves P_k and G_k: rows [U_k; I] S_k Z_k^T taken from [D_k; V_k^T].
        left = np.empty((n, d + rl, rl))
        left[:, :d] = U
        left[:, d:] = np.eye(rl)
        reduced = np.empty((n, d + rl, d))  # P_k above G_k
        reduced[:, :d] = D
        reduced[:, d:] = V.transpose(0, 2, 1)
        S = np.zeros((rl, ru))
        # The per-block loop is sequential (S_k feeds P_k): a handful of small products per
        # block, on views made once, with the inverse ufunc called without np.linalg.inv's
        # per-call wrapper (a singular pivot gives NaN, found below).
        steps = zip(left, Z.transpose(0, 2, 1), reduced, W, self._pivot_inverses, self._PE)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore", under="ignore"):
            for left_k, ZT_k, reduced_k, W_k, P_inv, PE in steps:
                X = left_k @ S
                reduced_k -= X @ ZT_k
                _inverse(reduced_k[:d], out=P_inv)
                np.matmul(P_inv, W_k - X[:d], out=PE)
                S = S + reduced_k[d:] @ PE
        self._pivots = reduced[:, :d]
        self._G = reduced[:, d:]
        if not np.all(np.isfinite(self._pivot_inverses)):
            pivots_finite = np.all(np.isfinite(self._pivots), axis=(1, 2))
            inverses_finite = np.all(np.isfinite(self._pivot_inverses), axis=(1, 2))
            first = int(np.argmin(inverses_finite))
            if pivots_finite[first]:
                raise np.linalg.LinAlgError(f"singular pivot block {first} of the tangent")
            raise np.linalg.LinAlgError("the block factorization of the tangent overflowed")

    def pivots_positive_definite(self) -> bool:
        """All pivot blocks positive definite (for a symmetric matrix: the matrix is)."""
        sym = 0.5 * (self._pivots + self._pivots.transpose(0, 2, 1))
        try:  # a batched Cholesky: a third of the time of the smallest eigenvalues
            np.linalg.cholesky(sym)
        except np.linalg.LinAlgError:
            return False
        return True

    def solve(self, rhs: np.ndarray, transpose: bool = False) -> np.ndarray:
        if transpose and not self._tangent.symmetric:
            if self._transposed is None:
                self._transposed = _BlockFactor(self._tangent.transpose())
            return self._transposed.solve(rhs)
        if self._forward is None:
            self._prepare_scans()
        assert self._forward is not None and self._backward is not None
        n, d = self._pivots.shape[:2]
        b = np.asarray(rhs, dtype=float)
        B = b.reshape(n, d, -1)
        P_inv, G, PE = self._pivot_inverses, self._G, self._PE
        # Forward: z_k = P_k^{-1} (b_k - U_k a_k) with a_{k+1} = a_k + G_k z_k, an affine
        # recurrence a_{k+1} = M_k a_k + G_k P_k^{-1} b_k run as a doubling scan.
        Pb = P_inv @ B
        a = np.zeros((n, G.shape[1], B.shape[2]))
        a[1:] = _run_scan(self._forward, (G @ Pb)[:-1])
        z = Pb - P_inv @ (self._U @ a)
        # Backward: x_k = z_k - P_k^{-1} E_k w_k with w_{k-1} = w_k + Z_k^T x_k, likewise.
        w = np.zeros((n, self._Z.shape[2], B.shape[2]))
        w[:-1] = _run_scan(self._backward, (self._ZT @ z)[:0:-1])[::-1]
        return (z - PE @ w).reshape(b.shape)

    def _prepare_scans(self) -> None:
        """The matrices of both recurrences, multiplied up for a doubling scan (done once)."""
        eye_l = np.eye(self._G.shape[1])
        eye_u = np.eye(self._Z.shape[2])
        self._ZT = self._Z.transpose(0, 2, 1)
        forward = eye_l - self._G @ self._pivot_inverses @ self._U  # M_k, (n, r_l, r_l)
        backward = eye_u - self._ZT @ self._PE  # N_k, (n, r_u, r_u)
        self._forward = _scan_levels(forward[1:-1])
        self._backward = _scan_levels(backward[1:-1][::-1])


def _scan_levels(matrices: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """The products a doubling scan of ``s_{i+1} = A_{i} s_i + v_i`` needs, per level.

    ``matrices[i]`` is the matrix applied between right-hand side ``i`` and ``i + 1``. Each level
    (shift ``s``) holds, for every position ``i >= s``, the product of the ``s`` matrices that
    carry ``v_{i-s}`` to position ``i``; they do not depend on the right-hand side.
    """
    levels = []
    current = np.concatenate([np.zeros((1, *matrices.shape[1:])), matrices])  # A before v_0
    shift = 1
    while shift < len(current):
        levels.append((shift, current[shift:].copy()))
        current[shift:] = current[shift:] @ current[:-shift]
        shift *= 2
    return levels


def _run_scan(levels: list[tuple[int, np.ndarray]], values: np.ndarray) -> np.ndarray:
    """States ``s_1 .. s_m`` of ``s_{i+1} = A_i s_i + v_i``, ``s_0 = 0``, from :func:`_scan_levels`.

    Hillis-Steele: log2(m) batched products instead of m sequential ones.
    """
    out = values.copy()
    for shift, products in levels:
        out[shift:] = out[shift:] + products @ out[:-shift]
    return out
