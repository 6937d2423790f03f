"""The source papers' methods, implemented faithfully as baselines for :mod:`observer`.

One module per paper, each citing the equations it implements:

- :mod:`observer.baselines.back`: Back et al. 2016, multi-section model with channel friction and
  helix compression, tip force from the tip position and the tensions.
- :mod:`observer.baselines.khan`: Khan et al., PRB chain with FBG shape, forces at known places
  by damped least squares.
- :mod:`observer.baselines.yaftian`: Yaftian, planar Euler-Bernoulli tip force from a polynomial
  centreline fit (pseudo-inverse), tension from motor current.
- :mod:`observer.baselines.yaftian_learned`: Yaftian, learned regressors and contact classifiers
  on the motor signals, trained on simulated palpation data (scikit-learn, ``baselines`` extra).
- :mod:`observer.baselines.yu`: Yu et al., dynamic Gaussian mixture kinematics with online
  update and closed-loop insertion / pitch / roll control:
  ``YuController(...).step(tip_measured, target) -> (tensions, insertion, roll)``;
  :mod:`observer.baselines.yu_steering`: the same behind the steering controllers' interface.

``benchmarks/compare.py`` runs them beside :class:`observer.ContactObserver` on the same data.
"""

from ._checks import MethodLimitError
from .back import BackEstimate, BackEstimator, BackModel, BackShape
from .khan import KhanEstimate, KhanEstimator
from .yaftian import MotorCurrentModel, YaftianEstimate, YaftianEstimator
from .yaftian_learned import LearnedTipForce, PalpationData, palpation_data, palpation_features
from .yu import DynamicGMM, YuCommand, YuController, YuTrainingData, yu_training_data
from .yu_steering import YuSteering

__all__ = [
    "BackEstimate",
    "BackEstimator",
    "BackModel",
    "BackShape",
    "DynamicGMM",
    "KhanEstimate",
    "KhanEstimator",
    "LearnedTipForce",
    "MethodLimitError",
    "MotorCurrentModel",
    "PalpationData",
    "YaftianEstimate",
    "YaftianEstimator",
    "YuCommand",
    "YuController",
    "YuSteering",
    "YuTrainingData",
    "palpation_data",
    "palpation_features",
    "yu_training_data",
]
