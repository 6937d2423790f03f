"""Low-overhead numeric evaluation of a CasADi function in a streaming loop.

A CasADi ``Function`` called from Python converts every NumPy argument to a ``DM`` and every
result back, which costs several times the evaluation itself for a function of a few
thousand operations (about 70 us against 25 us for the streaming check of three contacts).
CasADi's buffer interface evaluates in place, on NumPy arrays bound once.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

__all__ = ["BufferedFunction"]


class BufferedFunction:
    """A CasADi function of dense column inputs, evaluated into one flat NumPy vector.

    The inputs are concatenated into one vector (each column-major), and so are the outputs.

    Args:
        inputs: Symbolic inputs (dense SX columns or matrices).
        outputs: Symbolic outputs, functions of ``inputs``.
        name: Name of the CasADi function.
        cse: Evaluate common subexpressions once (CasADi's ``cse`` option).
    """

    def __init__(
        self, inputs: Sequence[ca.SX], outputs: Sequence[ca.SX], name: str, cse: bool = True
    ) -> None:
        flat_in = ca.vertcat(*[ca.vec(x) for x in inputs])
        flat_out = ca.vertcat(*[ca.vec(y) for y in outputs])
        self.function = ca.Function(name, [flat_in], [flat_out], {"cse": cse})
        self.input_sizes = [int(x.numel()) for x in inputs]
        self.output_sizes = [int(y.numel()) for y in outputs]
        self._input = np.zeros(self.function.nnz_in(0))
        self._output = np.zeros(self.function.nnz_out(0))
        self._buffer, self._evaluate = self.function.buffer()
        # (CasADi's type stubs ask for a size argument that its Python API does not take.)
        self._buffer.set_arg(0, memoryview(self._input))  # type: ignore[call-arg, arg-type]
        self._buffer.set_res(0, memoryview(self._output))  # type: ignore[call-arg, arg-type]

    def __call__(self, *values: ArrayLike) -> list[np.ndarray] | None:
        """Evaluate at numeric inputs (same order and sizes as the symbolic ones).

        Returns:
            One flat array per output (copies), or ``None`` if CasADi reports a failed
            evaluation. Non-finite values are returned as they are: the caller checks them.
        """
        start = 0
        for value, size in zip(values, self.input_sizes, strict=True):
            self._input[start : start + size] = np.ravel(value, order="F")
            start += size
        self._evaluate()
        if self._buffer.ret() != 0:
            return None
        result = self._output.copy()
        return np.split(result, np.cumsum(self.output_sizes[:-1]))
