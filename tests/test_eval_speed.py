"""Edge cases of the fast paths in the statics evaluation and the block factorization.

The fast paths are checked against the dense LAPACK solution and the dense matrix (references
that do not share the structured code); their everyday results are covered by
``tests/test_tangent.py`` and ``tests/test_derivatives.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from models import StructuredTangent


def random_tangent(rng: np.random.Generator, n: int = 7, d: int = 3) -> StructuredTangent:
    """A well-conditioned block-semiseparable matrix with generators of ranks 4 and 2."""
    blocks = rng.standard_normal((n, d, d)) + 6.0 * np.eye(d)
    return StructuredTangent(
        blocks,
        0.3 * rng.standard_normal((n, d, 4)),
        0.3 * rng.standard_normal((n, d, 4)),
        0.3 * rng.standard_normal((n, d, 2)),
        0.3 * rng.standard_normal((n, d, 2)),
    )


def test_block_factor_solves_like_dense(rng):
    tangent = random_tangent(rng)
    rhs = rng.standard_normal((tangent.size, 2))
    expected = np.linalg.solve(tangent.dense(), rhs)
    # Rounding of an O(n) recursion on a matrix of condition ~10 [-].
    x = tangent.factor(structured=True).solve(rhs)
    np.testing.assert_allclose(x, expected, rtol=1e-12, atol=1e-12)
    xt = tangent.factor(structured=True).solve(rhs, transpose=True)
    np.testing.assert_allclose(xt, np.linalg.solve(tangent.dense().T, rhs), rtol=1e-12, atol=1e-12)


def test_singular_pivot_block_is_named(rng):
    tangent = random_tangent(rng)
    blocks, U, Z = tangent.blocks.copy(), tangent.lower_left.copy(), tangent.upper_right.copy()
    # With U_2 = Z_2 = 0 the pivot of block 2 is D_2 itself: make it singular (rank 2).
    U[2], Z[2] = 0.0, 0.0
    blocks[2] = np.diag([1.0, 2.0, 0.0])
    singular = StructuredTangent(blocks, U, tangent.lower_right, tangent.upper_left, Z)
    with pytest.raises(np.linalg.LinAlgError, match="singular pivot block 2"):
        singular.factor(structured=True)


def test_overflowing_factor_is_reported(rng):
    tangent = random_tangent(rng)
    blocks = tangent.blocks.copy()
    blocks[1] = np.inf
    broken = StructuredTangent(
        blocks, tangent.lower_left, tangent.lower_right, tangent.upper_left, tangent.upper_right
    )
    with pytest.raises(np.linalg.LinAlgError, match="overflowed"):
        broken.factor(structured=True)
