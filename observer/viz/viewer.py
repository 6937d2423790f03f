"""Meshcat viewer of a catheter: smooth tube, tendons, frames, forces, environment, targets.

The scene is built once. A frame update (:meth:`Viewer.update`, :meth:`Viewer.show`) re-sends
only what moves: the tube and tendon vertex buffers (one message each; Meshcat has no partial
buffer update) and the transforms of the tip frame, the arrows, the ellipsoids and the labels.
Objects are created the first time they are needed and hidden, not deleted, when unused.

Everything sent is also kept in an in-process copy of the scene (:mod:`observer.viz.scene`), so
:meth:`Viewer.save_html` writes a self-contained HTML file with or without a server.

Meshcat 0.3 orbits its camera around the world origin; :meth:`Viewer.set_camera` therefore
moves the viewer's root so that the chosen target sits at the origin.
"""

from __future__ import annotations

import html
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import InputError
from ._checks import count, float_array, positive
from ._meshcat import (
    BufferMesh,
    Sprite,
    SpriteMaterial,
    TextTexture,
    index_array,
    meshcat,
    mg,
    pack_array,
)
from .backbone import Backbone, chain_nodes, joint_strains, sample_arc_lengths, smooth_backbone
from .colors import (
    ENVIRONMENT_COLOR,
    ESTIMATED_COLOR,
    TARGET_COLOR,
    TENDON_COLOR,
    TRUE_COLOR,
    hex_color,
    moment_colors,
    section_colors,
)
from .environment import (
    contact_force_arrows,
    obstacle_mesh,
    obstacle_pose,
    simulated_chain_pose,
)
from .forces import ForceArrow, as_force_arrows, force_arrows_from_loads
from .geometry import (
    arrow_poses,
    cone_mesh,
    cylinder_mesh,
    ellipsoid_pose,
    plane_mesh,
    sphere_mesh,
    tendon_polyline,
    tube_faces,
    tube_mesh,
)
from .scene import MirrorWindow, SceneTree

__all__ = ["Viewer"]

_COLOR_MODES = ("section", "moment")
# Default colours as plain float tuples (immutable defaults).
_ENVIRONMENT_RGB = tuple(float(c) for c in ENVIRONMENT_COLOR)
_TARGET_RGB = tuple(float(c) for c in TARGET_COLOR)


class _Layout:
    """Constant structure of the drawing of one chain (computed once per viewer).

    Holds the sample arc lengths, the tube's index buffer and section colours (packed once),
    the tendon routing at the samples and the sizes of arrows and labels.
    """

    def __init__(self, chain: Any, n_sides: int, samples_per_link: int) -> None:
        catheter = chain.catheter
        self.chain = chain
        self.length = float(catheter.length)
        self.radius = 0.5 * float(catheter.outer_diameter)
        self.n_links = int(chain.n_links)
        self.n_sides = n_sides
        self.joint_arc_lengths = np.asarray(chain.joint_arc_lengths, dtype=float)
        self.last_link_length = float(chain.link_lengths[-1])
        self.node_arc_lengths = np.concatenate([[0.0], self.joint_arc_lengths, [self.length]])
        anchors = [tendon.anchor for tendon in catheter.tendons]
        extra = np.concatenate([np.asarray(catheter.section_ends[:-1], dtype=float), anchors])
        self.arc_lengths = sample_arc_lengths(self.node_arc_lengths, samples_per_link, extra)
        self.n_rings = len(self.arc_lengths)
        self.n_vertices = self.n_rings * n_sides + 2
        self.index = pack_array(
            index_array(tube_faces(self.n_rings, n_sides, True), self.n_vertices), 1
        )
        sections = catheter.section_index(self.arc_lengths)
        self.n_sections = len(catheter.sections)
        self.section_ring_colors = section_colors(sections)
        self.section_color_attribute = (
            pack_array(self.vertex_colors(self.section_ring_colors), 3)
            if self.n_sections > 1
            else None
        )
        # Moment = EI * |bending strain| / h at each joint [N*m], interpolated to the samples.
        joint_sections = catheter.section_index(self.joint_arc_lengths)
        self.joint_moment_factor = np.array(
            [catheter.sections[i].bending_stiffness for i in joint_sections]
        ) / np.asarray(chain.segment_lengths, dtype=float)
        # All tendons at once: their samples (up to each anchor) concatenated, with the channel
        # offset and angle of each, and the index pairs of the line segments between samples.
        samples: list[np.ndarray] = []
        offsets: list[np.ndarray] = []
        angles: list[np.ndarray] = []
        starts: list[np.ndarray] = []
        tolerance = 1e-9 * self.length
        for tendon in catheter.tendons:
            index = np.flatnonzero(self.arc_lengths <= tendon.anchor + tolerance)
            first = int(sum(len(i) for i in samples))
            starts.append(first + np.arange(len(index) - 1))
            samples.append(index)
            offsets.append(np.full(len(index), float(tendon.offset)))
            angles.append(tendon.angle_at(self.arc_lengths[index]))
        self.tendon_samples = np.concatenate(samples) if samples else np.zeros(0, dtype=int)
        self.tendon_offsets = np.concatenate(offsets) if offsets else np.zeros(0)
        self.tendon_angles = np.concatenate(angles) if angles else np.zeros(0)
        start = np.concatenate(starts) if starts else np.zeros(0, dtype=int)
        self.tendon_segment_index = np.stack([start, start + 1], axis=1).ravel()
        diameter = 2.0 * self.radius
        self.shaft_radius = 0.18 * diameter
        self.head_radius = 0.45 * diameter
        self.head_length = 1.2 * diameter
        self.label_size = 0.5 * self.length
        self.triad_size = 0.15 * self.length

    def vertex_colors(self, ring_colors: np.ndarray) -> np.ndarray:
        """Per-vertex colours (rings, then the two cap centres) as a flat float32 array."""
        colors = np.repeat(ring_colors, self.n_sides, axis=0)
        colors = np.concatenate([colors, ring_colors[[0, -1]]])
        return np.ascontiguousarray(colors, dtype=np.float32).ravel()


@dataclass
class _Frame:
    """Everything one drawing shows, computed from plain data (no Meshcat involved)."""

    tube_vertices: np.ndarray  # flat float32 [m]
    tube_colors: dict | None  # packed per-vertex colours, None for a material colour
    tendon_segments: np.ndarray | None  # (2K, 3) [m], pairs of segment ends
    tip_pose: np.ndarray  # 4 x 4
    true: list  # (ArrowPoses, ellipsoid pose or None, label text, label position [m])
    estimated: list
    status: str | None  # tension label


class _ArrowSlot:
    """The objects of one force arrow (and, for estimates, its ellipsoid), created once."""

    def __init__(self, handle: Any, layout: _Layout, color: np.ndarray, ellipsoid: bool) -> None:
        self.handle = handle
        material = mg.MeshLambertMaterial(color=hex_color(color))
        shaft_v, shaft_f = cylinder_mesh(layout.shaft_radius, 12)
        head_v, head_f = cone_mesh(layout.head_radius, layout.head_length, 16)
        handle["shaft"].set_object(BufferMesh.from_arrays(shaft_v, shaft_f), material)
        handle["head"].set_object(BufferMesh.from_arrays(head_v, head_f), material)
        self.has_ellipsoid = ellipsoid
        if ellipsoid:
            handle["ellipsoid"].set_object(
                mg.Sphere(1.0),
                mg.MeshLambertMaterial(color=hex_color(color), opacity=0.25, depthWrite=False),
            )
        self.visible = True
        self.ellipsoid_visible = ellipsoid
        self.text: str | None = None

    def set_visible(self, visible: bool) -> None:
        if visible != self.visible:
            self.handle.set_property("visible", visible)
            self.visible = visible

    def set_ellipsoid_visible(self, visible: bool) -> None:
        if self.has_ellipsoid and visible != self.ellipsoid_visible:
            self.handle["ellipsoid"].set_property("visible", visible)
            self.ellipsoid_visible = visible


class _Drawing:
    """One catheter drawn under one scene path; the viewer has a live one, a recording many."""

    def __init__(self, handle: Any, viewer: Viewer) -> None:
        self.handle = handle
        self.layout = viewer._layout
        self.labels = viewer._labels
        layout = self.layout
        self.tube_material = mg.MeshPhongMaterial(
            color=0xFFFFFF if viewer._vertex_colored else hex_color(layout.section_ring_colors[0]),
            vertexColors=viewer._vertex_colored,
            opacity=viewer._tube_opacity,
            transparent=viewer._tube_opacity < 1.0,
            side=0,  # front faces only: a see-through tube shows the tendons, not its inside
            shininess=20,
        )
        self.tendon_material = mg.LineBasicMaterial(color=hex_color(TENDON_COLOR))
        handle["tip_frame"].set_object(mg.triad(layout.triad_size))
        self.slots: dict[str, list[_ArrowSlot]] = {"true": [], "estimated": []}
        self.status_text: str | None = None

    def draw(self, frame: _Frame) -> None:
        handle = self.handle
        geometry = BufferMesh(
            pack_array(frame.tube_vertices, 3),
            self.layout.index,
            frame.tube_colors,
        )
        handle["tube"].set_object(mg.Mesh(geometry, self.tube_material))
        if frame.tendon_segments is not None:
            handle["tendons"].set_object(
                mg.LineSegments(mg.PointsGeometry(frame.tendon_segments.T), self.tendon_material)
            )
        handle["tip_frame"].set_transform(frame.tip_pose)
        self._draw_arrows("true", frame.true, TRUE_COLOR)
        self._draw_arrows("estimated", frame.estimated, ESTIMATED_COLOR)
        if self.labels and frame.status != self.status_text:
            if frame.status is None:
                handle["status"].set_property("visible", False)
            else:
                below_base = np.array([0.0, 0.0, -0.1 * self.layout.length])
                self._label(handle["status"], frame.status, below_base, 1.2)
                if self.status_text is None:
                    handle["status"].set_property("visible", True)
            self.status_text = frame.status

    def _draw_arrows(self, kind: str, arrows: list, color: np.ndarray) -> None:
        slots = self.slots[kind]
        for i, (poses, ellipsoid, text, label_position) in enumerate(arrows):
            if i == len(slots):
                slots.append(
                    _ArrowSlot(self.handle[f"{kind}/{i}"], self.layout, color, kind == "estimated")
                )
            slot = slots[i]
            slot.set_visible(True)
            slot.handle["shaft"].set_transform(poses.shaft)
            slot.handle["head"].set_transform(poses.head)
            slot.set_ellipsoid_visible(ellipsoid is not None)
            if ellipsoid is not None:
                slot.handle["ellipsoid"].set_transform(ellipsoid)
            if self.labels:
                if text != slot.text:
                    self._label(slot.handle["label"], text, label_position)
                    slot.text = text
                else:
                    slot.handle["label"].set_transform(_translation(label_position))
        for slot in slots[len(arrows) :]:
            slot.set_visible(False)

    def _label(self, handle: Any, text: str, position: np.ndarray, size: float = 1.0) -> None:
        sprite = Sprite(SpriteMaterial(TextTexture(text)), size * self.layout.label_size)
        handle.set_object(sprite)
        handle.set_transform(_translation(position))


def _translation(position: np.ndarray) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, 3] = position
    return pose


class Viewer:
    """Browser viewer of a catheter, built on Meshcat.

    Args:
        model: The catheter (a :class:`models.Catheter`, discretized with ``n_links``) or its
            chain (a :class:`models.PRBChain`).
        vis: A ``meshcat.Visualizer`` to draw into (its server and path are used). ``None``
            starts a local Meshcat server on 127.0.0.1, or draws offline if ``server`` is false.
        open: Open the viewer's page in a browser tab (never waits for it).
        server: With ``vis=None``: start a Meshcat server (true) or keep the scene only in the
            process, for :meth:`save_html` and tests (false).
        n_links: Links of the chain when ``model`` is a catheter.
        prefix: Scene path of everything this viewer draws.
        force_scale: Arrow length per unit force [m/N]; also maps the covariance ellipsoids'
            standard deviations [N] to lengths.
        n_sigma: Standard deviations of the ellipsoids' semi-axes.
        color_by: ``"section"`` (one palette colour per section) or ``"moment"`` (bending
            moment EI |u_bend|, dark blue to yellow).
        moment_scale: Moment at the top of the colour map [N*m]; ``None`` = the largest
            moment of each frame.
        tube_opacity: Opacity of the tube in (0, 1]; below 1 the tendons inside show through.
        n_sides: Vertices around the tube.
        samples_per_link: Tube rings per link (the curve between joints is a cubic).
        labels: Draw text labels with force magnitudes [N] and the tendon tensions.
        background: Keep Meshcat's gradient background (false: plain white).
        grid: Show Meshcat's ground grid and world axes (sized for metres, not catheters).
        timeout: Seconds to wait for an answer of a server this viewer started.

    Example:
        >>> from models import PointLoad, presets
        >>> chain = presets.yaftian().discretize(50)
        >>> viewer = Viewer(chain, server=False)  # server=True: live, in a browser
        >>> viewer.show(chain.solve_statics([0.5, 0.0], loads=[PointLoad(0.04, [0.1, 0, 0])]))
        >>> viewer.save_html("catheter.html")  # doctest: +SKIP
    """

    def __init__(
        self,
        model: Any,
        vis: Any = None,
        *,
        open: bool = False,
        server: bool = True,
        n_links: int = 50,
        prefix: str = "catheter",
        force_scale: float = 0.05,
        n_sigma: float = 1.0,
        color_by: str = "section",
        moment_scale: float | None = None,
        tube_opacity: float = 0.6,
        n_sides: int = 16,
        samples_per_link: int = 3,
        labels: bool = True,
        background: bool = False,
        grid: bool = False,
        timeout: float = 10.0,
    ) -> None:
        self.chain = _as_chain(model, n_links)
        if color_by not in _COLOR_MODES:
            raise InputError(f"color_by: expected one of {_COLOR_MODES}, got {color_by!r}")
        self.force_scale = positive(force_scale, "force_scale")
        self.n_sigma = positive(n_sigma, "n_sigma")
        self.moment_scale = None if moment_scale is None else positive(moment_scale, "moment_scale")
        self._tube_opacity = positive(tube_opacity, "tube_opacity")
        if self._tube_opacity > 1.0:
            raise InputError(f"tube_opacity: must be in (0, 1], got {tube_opacity!r}")
        self._labels = bool(labels)
        self._layout = _Layout(
            self.chain,
            count(n_sides, "n_sides", 3),
            count(samples_per_link, "samples_per_link", 1),
        )
        self.color_by = color_by
        self._vertex_colored = color_by == "moment" or self._layout.n_sections > 1

        self._drew_estimates = False
        self._owned_server = None
        if vis is None:
            inner = None
            if server:
                started = meshcat.Visualizer()
                self._owned_server = started.window
                inner = started.window
            self._window = MirrorWindow(inner, timeout=timeout if inner is not None else None)
            root_path = meshcat.path.Path(("meshcat",))
        else:
            self._window = MirrorWindow(vis.window)
            root_path = vis.path
        self._vis = meshcat.Visualizer.view_into(self._window, root_path)
        self._root = self._vis[prefix]
        self._prefix = prefix

        self._vis["/Background"].set_property("visible", bool(background))
        self._vis["/Grid"].set_property("visible", bool(grid))
        self._vis["/Axes"].set_property("visible", bool(grid))
        self._root["base_frame"].set_object(mg.triad(self._layout.triad_size))
        self._live = _Drawing(self._root["live"], self)
        self.camera_position: np.ndarray | None = None
        self.camera_target: np.ndarray | None = None
        length = self._layout.length
        # From -y and somewhat above: bends in the x-z plane (toward a tendon at angle 0) are
        # seen in full, the catheter's length fills most of the height.
        self.set_camera(
            position=[0.3 * length, -1.05 * length, 1.1 * length],
            target=[0.25 * length, 0.0, 0.55 * length],
        )
        self.show_straight()
        if open:
            self._window.open()

    # ------------------------------------------------------------------ properties
    @property
    def url(self) -> str | None:
        """Address of the Meshcat page, or ``None`` when drawing offline."""
        return self._window.web_url

    @property
    def scene(self) -> SceneTree:
        """In-process copy of everything drawn (what :meth:`save_html` writes)."""
        return self._window.scene

    @property
    def visualizer(self) -> Any:
        """The ``meshcat.Visualizer`` at this viewer's root path (for custom objects)."""
        return self._root

    @property
    def root_path(self) -> str:
        """Scene path of the viewer's root, e.g. ``/meshcat/catheter``."""
        return self._root.path.lower()

    # ------------------------------------------------------------------ frames
    def show(
        self,
        equilibrium: Any,
        *,
        true_contacts: Iterable[Any] | None = None,
        estimated_contacts: Iterable[Any] | None = (),
        tensions: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        """Draw an equilibrium of the chain, with its applied loads as the true forces.

        Args:
            equilibrium: A :class:`models.Equilibrium` of this viewer's chain.
            true_contacts: True forces to draw; ``None`` for the equilibrium's point loads
                (:func:`observer.viz.force_arrows_from_loads`).
            estimated_contacts: Estimated contacts (``position``, ``force``, optional
                ``force_covariance``), e.g. from the contact observer.
            tensions: Tendon tensions to label [N]; ``None`` for the equilibrium's.
        """
        self._check_chain(equilibrium)
        if true_contacts is None:
            true_contacts = force_arrows_from_loads(equilibrium)
        if tensions is None:
            tensions = equilibrium.tensions
        frames = equilibrium.frames
        self.update(
            frames.origins,
            frames.rotations,
            true_contacts=true_contacts,
            estimated_contacts=estimated_contacts,
            tensions=tensions,
        )

    def update(
        self,
        origins_in_base: np.ndarray,
        rotations_link_to_base: np.ndarray,
        *,
        true_contacts: Iterable[Any] | None = (),
        estimated_contacts: Iterable[Any] | None = (),
        tensions: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        """Draw the chain at given link placements (plain data: no model objects needed).

        Args:
            origins_in_base: Link origins (joint positions) in the base frame, (n_links, 3)
                [m], e.g. ``equilibrium.frames.origins``.
            rotations_link_to_base: Link rotations, (n_links, 3, 3).
            true_contacts: True (applied or simulated) forces, contact-like objects.
            estimated_contacts: Estimated contacts, contact-like objects with an optional
                ``force_covariance`` [N^2].
            tensions: Tendon tensions to label [N], one per tendon, or ``None``.
        """
        self._live.draw(
            self._frame(
                origins_in_base, rotations_link_to_base, true_contacts, estimated_contacts, tensions
            )
        )

    def show_state(
        self,
        state: Any,
        *,
        estimated_contacts: Iterable[Any] | None = (),
        environment: Any = None,
    ) -> None:
        """Draw a simulated state: its shape, its contact forces as arrows, moved obstacles.

        Args:
            state: A :class:`models.SimulationState` of a simulator built on this viewer's
                chain (``Viewer(simulator.chain)``).
            estimated_contacts: Estimated contacts to draw next to the simulated ones.
            environment: The :class:`models.Environment` drawn by :meth:`add_environment`,
                to re-send its obstacles' poses (a moving wall); ``None`` to leave them.
        """
        frame, pose = self._state_frame(state, estimated_contacts)
        self._live.draw(frame)
        self._root["live"].set_transform(pose)
        if environment is not None:
            self.update_environment(environment)

    def _state_frame(self, state: Any, estimated_contacts: Iterable[Any] | None) -> tuple:
        """The frame of a simulated state in the chain's frame, and that frame's pose."""
        shape = getattr(state, "equilibrium", None)
        if shape is None or not hasattr(state, "contacts"):
            raise InputError(
                f"state: expected a models.SimulationState, got {type(state).__name__}"
            )
        configuration = getattr(shape, "configuration", None)
        if configuration is None:
            raise InputError(
                f"state.equilibrium: expected a models.SimulatedShape, got {type(shape).__name__}"
            )
        self._check_chain(configuration)  # the chain and link frames of the simulated shape
        pose = simulated_chain_pose(shape)
        rotation, translation = pose[:3, :3], pose[:3, 3]

        def to_chain(arrows: list[ForceArrow]) -> list[ForceArrow]:
            return [
                ForceArrow(
                    rotation.T @ (a.position - translation),
                    rotation.T @ a.force,
                    None
                    if a.force_covariance is None
                    else rotation.T @ a.force_covariance @ rotation,
                    a.arc_length,
                )
                for a in arrows
            ]

        simulated = contact_force_arrows(state.contacts, self._layout.radius)
        estimated = as_force_arrows(estimated_contacts, "estimated_contacts")
        frames = configuration.frames
        frame = self._frame(
            frames.origins,
            frames.rotations,
            to_chain(simulated),
            to_chain(estimated),
            getattr(state, "tensions", None),
        )
        return frame, pose

    def add_environment(
        self,
        environment: Any,
        *,
        size: float | None = None,
        color: Sequence[float] = _ENVIRONMENT_RGB,
        opacity: float = 0.3,
        n_sides: int = 24,
    ) -> list[str]:
        """Draw the obstacles of a :class:`models.Environment`, semi-transparent.

        Planes are squares of side ``size`` around their point, spheres UV spheres, vessels
        tubes of their lumen radius along the centreline (:mod:`observer.viz.environment`).
        Each is meshed once at its initial geometry and placed at its current pose;
        :meth:`update_environment` moves them.

        Args:
            environment: The environment (or a sequence of obstacles).
            size: Side of a plane's square [m]; ``None`` for the catheter's length.
            color: RGB colour in [0, 1].
            opacity: Opacity in (0, 1].
            n_sides: Resolution of spheres and vessels.

        Returns:
            The names of the objects (``obstacle_0``, ...), for :meth:`remove`.
        """
        obstacles = list(getattr(environment, "obstacles", environment))
        side = self._layout.length if size is None else positive(size, "size")
        material = _material(color, opacity)  # drawn on both sides (meshcat's default)
        names = []
        for index, obstacle in enumerate(obstacles):
            mesh = obstacle_mesh(obstacle, side, n_sides)
            name = f"obstacle_{index}"
            handle = self._environment(name)
            handle.set_object(BufferMesh.from_arrays(mesh.vertices, mesh.faces), material)
            handle.set_transform(obstacle_pose(obstacle))
            names.append(name)
        return names

    def update_environment(self, environment: Any) -> None:
        """Re-send the poses of the obstacles drawn by :meth:`add_environment` (moved walls)."""
        for index, obstacle in enumerate(getattr(environment, "obstacles", environment)):
            self._environment(f"obstacle_{index}").set_transform(obstacle_pose(obstacle))

    def show_straight(self) -> None:
        """Draw the chain straight, at rest, with no forces."""
        n = self._layout.n_links
        origins = np.zeros((n, 3))
        origins[:, 2] = self._layout.joint_arc_lengths
        self.update(origins, np.broadcast_to(np.eye(3), (n, 3, 3)))

    def _check_chain(self, equilibrium: Any) -> None:
        chain = getattr(equilibrium, "chain", None)
        if chain is None or not hasattr(equilibrium, "frames"):
            raise InputError(
                f"equilibrium: expected a models.Equilibrium, got {type(equilibrium).__name__}"
            )
        if chain is not self.chain and (
            chain.n_links != self.chain.n_links
            or not np.allclose(chain.joint_arc_lengths, self.chain.joint_arc_lengths)
        ):
            raise InputError(
                f"equilibrium: its chain has {chain.n_links} links, the viewer's "
                f"{self.chain.n_links} (or other joint positions): build the viewer from the "
                "same chain"
            )

    def _frame(
        self,
        origins_in_base: np.ndarray,
        rotations_link_to_base: np.ndarray,
        true_contacts: Iterable[Any] | None,
        estimated_contacts: Iterable[Any] | None,
        tensions: Sequence[float] | np.ndarray | None,
    ) -> _Frame:
        layout = self._layout
        n = layout.n_links
        origins = float_array(origins_in_base, "origins_in_base", [n, 3])
        rotations = float_array(rotations_link_to_base, "rotations_link_to_base", [n, 3, 3])
        nodes, pieces = chain_nodes(origins, rotations, layout.last_link_length)
        backbone = smooth_backbone(layout.node_arc_lengths, nodes, pieces, layout.arc_lengths)
        mesh = tube_mesh(backbone, layout.radius, layout.n_sides)
        tube_colors: dict | None
        if self.color_by == "moment":
            strains = joint_strains(pieces)
            joint_moments = layout.joint_moment_factor * np.linalg.norm(strains[:, :2], axis=1)
            moments = np.interp(layout.arc_lengths, layout.joint_arc_lengths, joint_moments)
            scale = self.moment_scale or float(moments.max())
            tube_colors = pack_array(layout.vertex_colors(moment_colors(moments, scale)), 3)
        else:
            tube_colors = layout.section_color_attribute
        tendon_segments = None
        if len(layout.tendon_samples):
            index = layout.tendon_samples
            channels = Backbone(
                backbone.arc_lengths[index], backbone.positions[index], backbone.frames[index]
            )
            points = tendon_polyline(channels, layout.tendon_offsets, layout.tendon_angles)
            tendon_segments = points[layout.tendon_segment_index]
        tip = np.eye(4)
        tip[:3, :3] = pieces[-1]
        tip[:3, 3] = nodes[-1]
        estimated = self._arrows(as_force_arrows(estimated_contacts, "estimated_contacts"), "est.")
        self._drew_estimates = self._drew_estimates or bool(estimated)
        status = None
        if tensions is not None:
            values = float_array(tensions, "tensions", [None])
            status = "T [N]: " + "  ".join(f"{t:.2f}" for t in values)
        frame = _Frame(
            tube_vertices=mesh.vertices.astype(np.float32).ravel(),
            tube_colors=tube_colors,
            tendon_segments=tendon_segments,
            tip_pose=tip,
            true=self._arrows(as_force_arrows(true_contacts, "true_contacts"), "true"),
            estimated=estimated,
            status=status,
        )
        return frame

    def _arrows(self, contacts: list[ForceArrow], kind: str) -> list:
        layout = self._layout
        arrows = []
        lift = 0.06 * layout.length * (1.0 if kind == "true" else -1.0)
        for contact in contacts:
            poses = arrow_poses(
                contact.position, contact.force, self.force_scale, layout.head_length
            )
            if poses is None:
                continue
            end = contact.position + self.force_scale * contact.force
            ellipsoid = None
            text = f"{kind} {contact.magnitude:.3f} N"
            if contact.force_covariance is not None:
                ellipsoid = ellipsoid_pose(
                    end, contact.force_covariance, self.force_scale, self.n_sigma
                )
                text = f"{kind} {contact.magnitude:.3f} \u00b1 {contact.magnitude_std:.3f} N"
            direction = contact.force / contact.magnitude
            label_position = end + 0.5 * layout.head_length * direction + [0.0, 0.0, lift]
            arrows.append((poses, ellipsoid, text, label_position))
        return arrows

    # ------------------------------------------------------------------ camera
    def set_camera(self, position: Sequence[float], target: Sequence[float]) -> None:
        """Look at ``target`` from ``position``, both in the base frame [m].

        The viewer's root is shifted by ``-target`` (Meshcat 0.3 orbits the world origin), so
        the mouse orbits around the target.
        """
        eye = float_array(position, "position", [3])
        centre = float_array(target, "target", [3])
        offset = eye - centre
        if np.linalg.norm(offset) == 0.0:
            raise InputError("position: must differ from target")
        self._root.set_transform(_translation(-centre))
        # The camera lives in a y-up frame: base (x, y, z) is (x, z, -y) there.
        self._vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(offset[0]), float(offset[2]), float(-offset[1])]
        )
        self.camera_position, self.camera_target = eye, centre

    # ------------------------------------------------------------------ environment
    def add_plane(
        self,
        name: str,
        point: Sequence[float],
        normal: Sequence[float],
        size: float,
        *,
        color: Sequence[float] = _ENVIRONMENT_RGB,
        opacity: float = 0.4,
    ) -> None:
        """Add a square piece of a plane (e.g. a tissue wall).

        Args:
            name: Name of the object (re-using a name replaces the object).
            point: Centre of the square in the base frame, (3,) [m].
            normal: Plane normal, (3,).
            size: Side of the square [m].
            color: RGB colour in [0, 1].
            opacity: Opacity in (0, 1].
        """
        vertices, faces = plane_mesh(point, normal, size)
        self._environment(name).set_object(
            BufferMesh.from_arrays(vertices, faces), _material(color, opacity)
        )

    def add_sphere(
        self,
        name: str,
        center: Sequence[float],
        radius: float,
        *,
        color: Sequence[float] = _ENVIRONMENT_RGB,
        opacity: float = 0.4,
    ) -> None:
        """Add a sphere of ``radius`` [m] centred at ``center`` (base frame, [m])."""
        handle = self._environment(name)
        handle.set_object(mg.Sphere(positive(radius, "radius")), _material(color, opacity))
        handle.set_transform(_translation(float_array(center, "center", [3])))

    def add_box(
        self,
        name: str,
        center: Sequence[float],
        lengths: Sequence[float],
        *,
        rotation: np.ndarray | None = None,
        color: Sequence[float] = _ENVIRONMENT_RGB,
        opacity: float = 0.4,
    ) -> None:
        """Add a box with edge ``lengths`` (x, y, z of the box) [m] at ``center`` [m].

        Args:
            name: Object name.
            center: Box centre in the base frame, (3,) [m].
            lengths: Edge lengths along the box axes, (3,) [m].
            rotation: Box to base rotation, (3, 3); ``None`` for axis-aligned.
            color: RGB colour in [0, 1].
            opacity: Opacity in (0, 1].
        """
        edges = float_array(lengths, "lengths", [3])
        if np.any(edges <= 0.0):
            raise InputError(f"lengths: must be > 0 m, got {edges.tolist()}")
        pose = _translation(float_array(center, "center", [3]))
        if rotation is not None:
            pose[:3, :3] = float_array(rotation, "rotation", [3, 3])
        handle = self._environment(name)
        handle.set_object(mg.Box(edges.tolist()), _material(color, opacity))
        handle.set_transform(pose)

    def add_mesh(
        self,
        name: str,
        source: str | Path | np.ndarray,
        faces: np.ndarray | None = None,
        *,
        scale: float = 1.0,
        pose: np.ndarray | None = None,
        color: Sequence[float] = _ENVIRONMENT_RGB,
        opacity: float = 0.4,
    ) -> None:
        """Add a triangle mesh: an STL or OBJ file, or vertex and face arrays.

        Args:
            name: Object name.
            source: Path of a ``.stl`` or ``.obj`` file, or the vertices (V, 3) in file units.
            faces: Triangles (F, 3) when ``source`` is an array of vertices.
            scale: Metres per file unit (``1e-3`` for a mesh in millimetres) [m].
            pose: Mesh to base pose, 4 x 4 [m]; ``None`` for the identity.
            color: RGB colour in [0, 1].
            opacity: Opacity in (0, 1].
        """
        material = _material(color, opacity)
        if isinstance(source, str | Path):
            path = Path(source)
            suffix = path.suffix.lower()
            if not path.is_file():
                raise InputError(f"source: no such mesh file {path}")
            if suffix == ".stl":
                geometry = mg.StlMeshGeometry.from_file(str(path))
            elif suffix == ".obj":
                geometry = mg.ObjMeshGeometry.from_file(str(path))
            else:
                raise InputError(f"source: expected a .stl or .obj file, got {path.name}")
        else:
            vertices = float_array(source, "source", [None, 3])
            if faces is None:
                raise InputError("faces: required when source is an array of vertices")
            triangles = np.asarray(faces)
            if triangles.ndim != 2 or triangles.shape[1] != 3:
                raise InputError(f"faces: expected shape (F, 3), got {triangles.shape}")
            if triangles.size and (triangles.min() < 0 or triangles.max() >= len(vertices)):
                raise InputError(f"faces: indices must lie in [0, {len(vertices) - 1}]")
            geometry = BufferMesh.from_arrays(vertices, triangles)
        transform = np.eye(4) if pose is None else float_array(pose, "pose", [4, 4]).copy()
        transform[:3, :3] = transform[:3, :3] * positive(scale, "scale")
        handle = self._environment(name)
        handle.set_object(geometry, material)
        handle.set_transform(transform)

    def set_targets(
        self,
        name: str,
        points: np.ndarray,
        *,
        radius: float | None = None,
        color: Sequence[float] = _TARGET_RGB,
    ) -> None:
        """Draw target points as small spheres (one object; calling again moves them).

        Args:
            name: Name of the set of targets.
            points: Target positions in the base frame, (N, 3) [m].
            radius: Marker radius [m]; ``None`` for half the catheter radius.
            color: RGB colour in [0, 1].
        """
        targets = float_array(points, "points", [None, 3])
        r = 0.5 * self._layout.radius if radius is None else positive(radius, "radius")
        vertices, faces = sphere_mesh(r)
        all_vertices = (targets[:, None, :] + vertices[None]).reshape(-1, 3)
        all_faces = (faces[None] + len(vertices) * np.arange(len(targets))[:, None, None]).reshape(
            -1, 3
        )
        self._root[f"targets/{name}"].set_object(
            BufferMesh.from_arrays(all_vertices, all_faces), _material(color, 1.0)
        )

    def set_trajectory(
        self,
        name: str,
        points: np.ndarray,
        *,
        color: Sequence[float] = _TARGET_RGB,
    ) -> None:
        """Draw a trajectory as a polyline through ``points`` (base frame, (N, 3) [m])."""
        path = float_array(points, "points", [None, 3])
        if len(path) < 2:
            raise InputError(f"points: a trajectory needs at least 2 points, got {len(path)}")
        self._root[f"trajectories/{name}"].set_object(
            mg.Line(mg.PointsGeometry(path.T), mg.LineBasicMaterial(color=hex_color(color)))
        )

    def remove(self, name: str) -> None:
        """Delete the environment object, targets or trajectory called ``name``."""
        for group in ("environment", "targets", "trajectories"):
            self._root[f"{group}/{name}"].delete()

    def _environment(self, name: str) -> Any:
        if not name or "/" in name:
            raise InputError(f"name: expected a non-empty name without '/', got {name!r}")
        return self._root[f"environment/{name}"]

    # ------------------------------------------------------------------ recording and export
    def recording(self, fps: float = 10.0, name: str = "recording") -> Any:
        """Start a recorded session (see :class:`observer.viz.Recording`)."""
        from .recording import Recording

        return Recording(self, fps=fps, name=name)

    def legend_html(self) -> str:
        """The legend of the HTML export: colours, arrow scale, catheter name."""

        def swatch(rgb: np.ndarray) -> str:
            return f'<span class="swatch" style="background:#{hex_color(rgb):06x}"></span>'

        catheter = self.chain.catheter
        parts = [f"<b>{html.escape(catheter.name)}</b> ({self.chain.n_links} links)"]
        if self._drew_estimates:
            estimated = (
                f"{swatch(ESTIMATED_COLOR)}estimated force ({self.n_sigma:g}&sigma; ellipsoid)"
            )
        else:
            estimated = "no estimate drawn"
        parts.append(f"{swatch(TRUE_COLOR)}true force &nbsp; {estimated}")
        parts.append(f"arrows: {1e3 * self.force_scale:g} mm per N")
        if self.color_by == "section":
            names = [
                f"{swatch(section_colors(np.array([i]))[0])}{html.escape(s.name or f'section {i}')}"
                for i, s in enumerate(catheter.sections)
            ]
            parts.append("tube: " + " &nbsp; ".join(names))
        else:
            parts.append("tube: bending moment EI|u|, dark blue (0) to yellow")
        return "<br>".join(parts)

    def static_html(self, title: str | None = None) -> str:
        """Self-contained HTML page of the current scene (no server or network needed)."""
        return self.scene.static_html(
            title=title or f"{self.chain.catheter.name} - catheter-observer",
            legend=self.legend_html(),
        )

    def save_html(self, path: str | Path, title: str | None = None) -> Path:
        """Write :meth:`static_html` to ``path`` and return the path."""
        path = Path(path)
        path.write_text(self.static_html(title), encoding="utf-8")
        return path

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Stop the Meshcat server this viewer started (a no-op otherwise)."""
        window, self._owned_server = self._owned_server, None
        if window is None:
            return
        process = getattr(window, "server_proc", None)
        if process is not None and process.poll() is None:
            process.kill()
            process.wait(timeout=10)
            for stream in (process.stdout, process.stderr):
                if stream is not None:
                    stream.close()
        socket = getattr(window, "zmq_socket", None)
        if socket is not None:
            socket.close(linger=0)
        self._window.inner = None

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __repr__(self) -> str:
        where = self.url or "offline"
        return f"Viewer({self.chain!r}, {where})"


def _material(color: Sequence[float], opacity: float) -> Any:
    alpha = positive(opacity, "opacity")
    if alpha > 1.0:
        raise InputError(f"opacity: must be in (0, 1], got {opacity!r}")
    rgb = float_array(color, "color", [3])
    return mg.MeshLambertMaterial(color=hex_color(rgb), opacity=alpha, depthWrite=alpha >= 1.0)


def _as_chain(model: Any, n_links: int) -> Any:
    from models import Catheter, PRBChain

    if isinstance(model, PRBChain):
        return model
    if isinstance(model, Catheter):
        return model.discretize(count(n_links, "n_links", 1))
    raise InputError(
        f"model: expected a models.Catheter or models.PRBChain, got {type(model).__name__}"
    )
