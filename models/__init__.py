"""Physics of tendon-driven catheters: description, PRB chain, tendons, statics.

Example:
    >>> from models import presets, PointLoad
    >>> chain = presets.yaftian().discretize(n_links=50)
    >>> eq = chain.solve_statics(tensions=[0.5, 0.0], loads=[PointLoad(0.04, force=[0.1, 0, 0])])
    >>> eq.tip_position  # doctest: +SKIP
"""

from . import presets, recording, scenarios, sensors, trials
from .calibration import (
    FrictionEstimate,
    LoadDeflectionTrial,
    MotorConstantEstimate,
    StiffnessEstimate,
    TrackerRegistration,
    fit_channel_friction,
    fit_motor_constant,
    fit_section_stiffness,
    register_tracker,
    wrap_angle,
)
from .catheter import Catheter, Section, Tendon
from .chain import PRBChain
from .configuration import Configuration
from .environment import Environment
from .exceptions import ConvergenceError, ModelError, ModelTooLargeError, ParameterError
from .kinematics import LinkFrames
from .loads import PointLoad
from .obstacles import Obstacle, Plane, Proximity, Sphere, Vessel
from .simulator import ContactSimulator, SimulatedContact, SimulatedShape, SimulationState
from .statics import JOINT_RANGE, Equilibrium, StaticsSolver, tension_jacobian
from .strain import joint_strain
from .symbolic import SymbolicChain
from .tangent import StructuredTangent, TangentFactor
from .tendons import tendon_lengths
from .tissue import Tissue

__all__ = [
    "FrictionEstimate",
    "LoadDeflectionTrial",
    "MotorConstantEstimate",
    "StiffnessEstimate",
    "TrackerRegistration",
    "fit_channel_friction",
    "fit_motor_constant",
    "fit_section_stiffness",
    "register_tracker",
    "wrap_angle",
    "Catheter",
    "Configuration",
    "ContactSimulator",
    "Environment",
    "ConvergenceError",
    "Equilibrium",
    "LinkFrames",
    "JOINT_RANGE",
    "ModelError",
    "ModelTooLargeError",
    "Obstacle",
    "ParameterError",
    "PRBChain",
    "PointLoad",
    "Plane",
    "Proximity",
    "Section",
    "SimulatedContact",
    "SimulatedShape",
    "SimulationState",
    "Sphere",
    "StaticsSolver",
    "StructuredTangent",
    "SymbolicChain",
    "TangentFactor",
    "Tendon",
    "Tissue",
    "Vessel",
    "joint_strain",
    "presets",
    "recording",
    "scenarios",
    "sensors",
    "tendon_lengths",
    "trials",
    "tension_jacobian",
]
