"""Online layer on top of :mod:`models`: contact estimation, steering, visualization.

The Meshcat viewer lives in :mod:`observer.viz` and is imported on first use, so that
``import observer`` works without the ``viz`` extra.
"""

from .bounds import cramer_rao_bound
from .camera import CameraShape, ImageFrame, extract_centerline, render_catheter_image
from .contact_observer import Contact, ContactEstimate, ContactObserver, EstimateStatus, Surface
from .control import ControlStatus, SteeringCommand, SteeringMPC, TipTarget
from .exceptions import InputError, MissingDependencyError, ObserverError
from .measurement import ShapeMeasurement
from .qp import QPSolver
from .settings import ObserverSettings

__all__ = [
    "CameraShape",
    "ImageFrame",
    "extract_centerline",
    "render_catheter_image",
    "Contact",
    "ContactEstimate",
    "ContactObserver",
    "ControlStatus",
    "EstimateStatus",
    "InputError",
    "MissingDependencyError",
    "ObserverError",
    "ObserverSettings",
    "QPSolver",
    "ShapeMeasurement",
    "SteeringCommand",
    "SteeringMPC",
    "Surface",
    "TipTarget",
    "cramer_rao_bound",
]
