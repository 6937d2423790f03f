"""Model-predictive steering of the catheter's tip: position and contact force.

Example:
    >>> from models import presets
    >>> from observer import SteeringMPC, TipTarget
    >>> mpc = SteeringMPC(presets.back2016(), n_links=30, horizon=10, dt=0.01)
    >>> # cmd = mpc.step(tensions=T, shape=measurement, target=TipTarget(position=p_ref))
"""

from .actuators import ActuatorLayout
from .command import ControlStatus, SteeringCommand
from .contact_filter import ContactSmoothing, ContactTracker, TrackedContact
from .mpc import SteeringMPC, tip_measurement
from .target import TipTarget
from .tension_gains import TensionCalibration, TensionGains

__all__ = [
    "ActuatorLayout",
    "ContactSmoothing",
    "ContactTracker",
    "ControlStatus",
    "SteeringCommand",
    "SteeringMPC",
    "TensionCalibration",
    "TensionGains",
    "TipTarget",
    "TrackedContact",
    "tip_measurement",
]
