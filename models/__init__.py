"""Physics of tendon-driven catheters: description, PRB chain, tendons, statics.

Example:
    >>> from models import presets, PointLoad
    >>> chain = presets.yaftian().discretize(n_links=50)
    >>> eq = chain.solve_statics(tensions=[0.5, 0.0], loads=[PointLoad(0.04, force=[0.1, 0, 0])])
    >>> eq.tip_position  # doctest: +SKIP
"""

from . import presets, sensors
from .catheter import Catheter, Section, Tendon
from .chain import PRBChain
from .configuration import Configuration
from .exceptions import ConvergenceError, ModelError, ModelTooLargeError, ParameterError
from .kinematics import LinkFrames
from .loads import PointLoad
from .statics import JOINT_RANGE, Equilibrium, StaticsSolver, tension_jacobian
from .strain import joint_strain
from .symbolic import SymbolicChain
from .tangent import StructuredTangent, TangentFactor
from .tendons import tendon_lengths

__all__ = [
    "Catheter",
    "Configuration",
    "ConvergenceError",
    "Equilibrium",
    "LinkFrames",
    "JOINT_RANGE",
    "ModelError",
    "ModelTooLargeError",
    "ParameterError",
    "PRBChain",
    "PointLoad",
    "Section",
    "StaticsSolver",
    "StructuredTangent",
    "SymbolicChain",
    "TangentFactor",
    "Tendon",
    "joint_strain",
    "presets",
    "sensors",
    "tendon_lengths",
    "tension_jacobian",
]
