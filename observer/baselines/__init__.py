"""The source papers' methods, implemented faithfully as baselines for :mod:`observer`.

One module per paper, each citing the equations it implements:

- :mod:`observer.baselines.khan`: Khan et al., PRB chain with FBG shape, forces at known places
  by damped least squares.

``benchmarks/compare.py`` runs them beside :class:`observer.ContactObserver` on the same data.
"""

from ._checks import MethodLimitError
from .khan import KhanEstimate, KhanEstimator

__all__ = [
    "KhanEstimate",
    "KhanEstimator",
    "MethodLimitError",
]
