"""Browser visualization of the catheter model and the observer's estimates, on Meshcat.

The geometry (:mod:`observer.viz.backbone`, :mod:`observer.viz.geometry`), the colours and the
plain-data contacts import without Meshcat. The viewer, the recordings and the HTML export need
the ``viz`` extra (``pip install "catheter-observer[viz]"``); importing them without it raises
:class:`observer.MissingDependencyError` naming that extra.

Example:
    >>> from models import presets, PointLoad
    >>> from observer.viz import Viewer
    >>> chain = presets.yaftian().discretize(50)
    >>> viewer = Viewer(chain, server=False)  # server=True (default) for a live browser view
    >>> viewer.show(chain.solve_statics([0.5, 0.0], loads=[PointLoad(0.04, [0.1, 0.0, 0.0])]))
    >>> path = viewer.save_html("catheter.html")  # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .backbone import Backbone, chain_nodes, joint_strains, sample_arc_lengths, smooth_backbone
from .colors import ESTIMATED_COLOR, SECTION_PALETTE, TRUE_COLOR
from .environment import (
    ObstacleMesh,
    contact_force_arrows,
    obstacle_mesh,
    obstacle_pose,
    simulated_chain_pose,
    transported_frames,
    vessel_mesh,
)
from .forces import ForceArrow, as_force_arrows, force_arrows_from_loads
from .geometry import (
    ArrowPoses,
    TubeMesh,
    arrow_poses,
    cone_mesh,
    cylinder_mesh,
    ellipsoid_pose,
    plane_mesh,
    rotation_to,
    sphere_mesh,
    tendon_polyline,
    transform_points,
    tube_faces,
    tube_mesh,
)

if TYPE_CHECKING:
    from .recording import Recording
    from .scene import MirrorWindow, SceneTree
    from .viewer import Viewer

__all__ = [
    "ArrowPoses",
    "Backbone",
    "ESTIMATED_COLOR",
    "ForceArrow",
    "MirrorWindow",
    "ObstacleMesh",
    "Recording",
    "SECTION_PALETTE",
    "SceneTree",
    "TRUE_COLOR",
    "TubeMesh",
    "Viewer",
    "arrow_poses",
    "as_force_arrows",
    "chain_nodes",
    "cone_mesh",
    "contact_force_arrows",
    "cylinder_mesh",
    "ellipsoid_pose",
    "force_arrows_from_loads",
    "joint_strains",
    "obstacle_mesh",
    "obstacle_pose",
    "plane_mesh",
    "rotation_to",
    "sample_arc_lengths",
    "simulated_chain_pose",
    "smooth_backbone",
    "sphere_mesh",
    "tendon_polyline",
    "transform_points",
    "transported_frames",
    "tube_faces",
    "tube_mesh",
    "vessel_mesh",
]

# Names that need meshcat, and their module: imported on first access (PEP 562).
_LAZY = {
    "MirrorWindow": ".scene",
    "Recording": ".recording",
    "SceneTree": ".scene",
    "Viewer": ".viewer",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(module, __name__), name)
