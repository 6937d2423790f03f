"""Recorded sessions: a sequence of frames played by Meshcat's animation API, saved as HTML.

Meshcat animates transforms and properties, not vertex buffers, so a deforming tube cannot be
keyframed directly. A :class:`Recording` is a flipbook instead: every frame is drawn once, in full
(tube, tendons, tip frame, arrows, labels), under its own scene path, and the animation switches
the frames' ``visible`` property on and off (three.js boolean tracks, discrete in time). The
result plays in the live viewer and in the self-contained HTML file of
:meth:`Recording.save_html`, which needs no server and no network.

Example:
    >>> import numpy as np
    >>> from models import presets
    >>> from observer.viz import Viewer
    >>> chain = presets.yaftian().discretize(20)
    >>> viewer = Viewer(chain, server=False)
    >>> recording = viewer.recording(fps=10)
    >>> for tension in np.linspace(0.0, 1.5, 4):
    ...     _ = recording.add(chain.solve_statics([tension, 0.0]))
    >>> recording.save_html("sweep.html")  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import InputError
from ._checks import positive
from ._meshcat import meshcat
from .forces import force_arrows_from_loads

if TYPE_CHECKING:
    from .viewer import Viewer

__all__ = ["Recording"]


class Recording:
    """A sequence of frames of one viewer, played back with Meshcat's animation API.

    Adding a frame draws it at once (the live view shows the newest frame, the viewer's own
    live drawing is hidden while recording); :meth:`play` sends the animation.

    Args:
        viewer: The viewer to record into.
        fps: Playback rate [frames/s].
        name: Scene path of the recording under the viewer's root.

    Attributes:
        fps: Playback rate [frames/s].
        n_frames: Number of frames recorded.
    """

    def __init__(self, viewer: Viewer, fps: float = 10.0, name: str = "recording") -> None:
        if not name or "/" in name:
            raise InputError(f"name: expected a non-empty name without '/', got {name!r}")
        self.viewer = viewer
        self.fps = positive(fps, "fps")
        self.name = name
        self.n_frames = 0
        # Obstacle poses per frame (add_state with an environment): animated as transforms.
        self._obstacle_poses: dict[str, list[tuple[int, np.ndarray]]] = {}
        viewer.visualizer[name].delete()  # a new recording under the same name replaces it
        viewer.visualizer["live"].set_property("visible", False)

    @property
    def duration(self) -> float:
        """Playback duration [s]."""
        return self.n_frames / self.fps

    def frame_path(self, index: int) -> str:
        """Scene path of frame ``index``."""
        return f"{self.viewer.root_path}/{self.name}/{index:05d}"

    def add(
        self,
        equilibrium: Any,
        *,
        true_contacts: Iterable[Any] | None = None,
        estimated_contacts: Iterable[Any] | None = (),
        tensions: Sequence[float] | np.ndarray | None = None,
    ) -> int:
        """Record a frame of an equilibrium (same arguments as :meth:`Viewer.show`).

        Returns:
            The index of the frame.
        """
        viewer = self.viewer
        viewer._check_chain(equilibrium)
        if true_contacts is None:
            true_contacts = force_arrows_from_loads(equilibrium)
        if tensions is None:
            tensions = equilibrium.tensions
        frames = equilibrium.frames
        return self.add_frame(
            frames.origins,
            frames.rotations,
            true_contacts=true_contacts,
            estimated_contacts=estimated_contacts,
            tensions=tensions,
        )

    def add_frame(
        self,
        origins_in_base: np.ndarray,
        rotations_link_to_base: np.ndarray,
        *,
        true_contacts: Iterable[Any] | None = (),
        estimated_contacts: Iterable[Any] | None = (),
        tensions: Sequence[float] | np.ndarray | None = None,
    ) -> int:
        """Record a frame from plain data (same arguments as :meth:`Viewer.update`).

        Returns:
            The index of the frame.
        """
        from .viewer import _Drawing

        viewer = self.viewer
        frame = viewer._frame(
            origins_in_base, rotations_link_to_base, true_contacts, estimated_contacts, tensions
        )
        index = self.n_frames
        handle = viewer.visualizer[f"{self.name}/{index:05d}"]
        _Drawing(handle, viewer).draw(frame)
        if index > 0:
            viewer.visualizer[f"{self.name}/{index - 1:05d}"].set_property("visible", False)
        self.n_frames += 1
        return index

    def add_state(
        self,
        state: Any,
        *,
        estimated_contacts: Iterable[Any] | None = (),
        environment: Any = None,
    ) -> int:
        """Record a frame of a simulated state (same arguments as :meth:`Viewer.show_state`).

        With ``environment`` (drawn by :meth:`Viewer.add_environment`), the obstacles' poses
        are recorded too and play back with the frames (a moving wall).

        Returns:
            The index of the frame.
        """
        from .environment import obstacle_pose
        from .viewer import _Drawing

        viewer = self.viewer
        frame, pose = viewer._state_frame(state, estimated_contacts)
        index = self.n_frames
        handle = viewer.visualizer[f"{self.name}/{index:05d}"]
        _Drawing(handle, viewer).draw(frame)
        handle.set_transform(pose)
        if index > 0:
            viewer.visualizer[f"{self.name}/{index - 1:05d}"].set_property("visible", False)
        if environment is not None:
            viewer.update_environment(environment)
            for i, obstacle in enumerate(getattr(environment, "obstacles", environment)):
                path = f"environment/obstacle_{i}"
                self._obstacle_poses.setdefault(path, []).append((index, obstacle_pose(obstacle)))
        self.n_frames += 1
        return index

    def animation(self) -> Any:
        """The ``meshcat.animation.Animation`` that shows frame k during [k, k + 1) / fps."""
        n = self.n_frames
        animation = meshcat.animation.Animation(default_framerate=self.fps)
        root = self.viewer.visualizer
        for k in range(n):
            keys = {0: k == 0, k: True, k + 1: k == n - 1, n: k == n - 1}
            clip = meshcat.animation.AnimationClip(fps=self.fps)
            for time, visible in sorted(keys.items()):
                clip.set_property(time, "visible", "boolean", bool(visible))
            animation.clips[root[f"{self.name}/{k:05d}"].path] = clip
        for path, poses in self._obstacle_poses.items():
            for k, pose in poses:
                with animation.at_frame(root, k) as frame:
                    frame[path].set_transform(pose)
        return animation

    def play(self, repetitions: int = 1, autoplay: bool = True) -> None:
        """Send the animation to the viewer (and to its HTML export).

        Args:
            repetitions: How many times it plays.
            autoplay: Start playing on load; otherwise the last frame shows until "play" is
                pressed in the viewer's Animations menu.
        """
        if self.n_frames == 0:
            raise InputError("recording: no frames recorded; add frames before playing")
        self.viewer._vis.set_animation(self.animation(), play=autoplay, repetitions=repetitions)

    def discard(self) -> None:
        """Delete the recorded frames and show the viewer's live drawing again."""
        self.viewer.visualizer[self.name].delete()
        self.viewer.visualizer["live"].set_property("visible", True)
        self.n_frames = 0

    def save_html(self, path: str | Path, title: str | None = None, autoplay: bool = True) -> Path:
        """Send the animation and write the self-contained HTML file of the session.

        Args:
            path: File to write.
            title: Page title.
            autoplay: Start playing when the page opens.

        Returns:
            The path written.
        """
        self.play(autoplay=autoplay)
        return self.viewer.save_html(path, title)
