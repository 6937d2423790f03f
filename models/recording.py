"""Recorded experiments in HDF5: the documented file format, its reader and its writers.

A recording holds what a lab set-up measures on a tendon-driven catheter over time: tendon
tensions (or motor currents), tracked backbone points, FBG curvatures and a tip pose, each with
its noise, the catheter description as YAML text, and optionally the true contacts (``truth/``)
and the observer's estimates (``estimate/``). The layout is fixed, so that a recording can be
written with plain h5py; ``docs/recording.md`` describes it field by field.

Reading validates the whole layout on opening (attributes, dataset shapes, units, the catheter,
the times) and each block of frames as it streams (NaN or infinite values name the dataset and
the frame). Nothing in a file is executed: the catheter YAML goes through the safe loader of
:mod:`models.catheter`, and only numeric datasets and plain attributes are read.

Contacts (``truth/`` and ``estimate/``) vary in number from frame to frame: they are stored as
arrays padded to the largest count K with NaN, with ``count`` (F,) saying how many of the K
slots of each frame are used (the first ``count[k]``).

Example:
    >>> import numpy as np
    >>> from models import recording, scenarios
    >>> path = recording.simulate_recording(
    ...     "press.h5", scenarios.press_wall(steps=4), rng=np.random.default_rng(0)
    ... )  # doctest: +SKIP
    >>> with recording.Recording(path) as rec:  # doctest: +SKIP
    ...     for frame in rec.iter_frames():
    ...         frame.time, frame.tensions
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._validation import brief_text
from .catheter import MAX_YAML_BYTES, Catheter, _RefusedYAML, _yaml_loader
from .exceptions import ParameterError

__all__ = [
    "FORMAT",
    "VERSION",
    "ContactTrack",
    "Frame",
    "Recording",
    "RecordingError",
    "RecordingWriter",
    "catheter_from_yaml_text",
    "simulate_recording",
    "write_contact_track",
]

#: Value of the root attribute ``format``.
FORMAT = "catheter-recording"
#: Version of the layout this module reads and writes.
VERSION = 1
#: Frames read per block by :meth:`Recording.iter_frames` (bounds the memory of a read).
DEFAULT_BLOCK = 1024

#: Accepted ``units`` attributes per physical kind, with the factor to SI.
UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3},
    "length": {"m": 1.0, "mm": 1e-3},
    "curvature": {"1/m": 1.0, "1/mm": 1e3},
    "force": {"N": 1.0},
    "current": {"A": 1.0, "mA": 1e-3},
    "rotation": {"1": 1.0, "": 1.0},
}


class RecordingError(ParameterError):
    """A recording file is missing, not HDF5, truncated, or breaks the layout.

    The message names the file and the dataset or attribute at fault.
    """


@dataclass(frozen=True, eq=False)
class Frame:
    """One frame of a recording, in SI units (base frame).

    Attributes:
        index: Frame number, from 0.
        time: Time of the frame [s].
        tensions: Proximal tendon tensions, (m,) [N] (from ``motor_current`` if so recorded).
        tension_std: Their standard deviation, (m,) [N].
        arc_lengths: Arc lengths of the tracked points, (N,) [m], or ``None``.
        positions: Their positions, (N, 3) [m], or ``None``.
        position_std: Their noise per coordinate [m] (scalar or array).
        curvature_arc_lengths: Arc lengths of the FBG gratings, (M,) [m], or ``None``.
        curvatures: Bending curvatures (u1, u2), (M, 2) [1/m], or ``None``.
        curvature_std: Their noise [1/m].
        tip_position: Tip position, (3,) [m], or ``None``.
        tip_position_std: Its noise [m].
        tip_rotation: Tip rotation, tip to base frame, (3, 3), or ``None``.
        tip_rotation_std: Its noise per axis [rad].
    """

    index: int
    time: float
    tensions: np.ndarray
    tension_std: np.ndarray
    arc_lengths: np.ndarray | None = None
    positions: np.ndarray | None = None
    position_std: float | np.ndarray = 0.0
    curvature_arc_lengths: np.ndarray | None = None
    curvatures: np.ndarray | None = None
    curvature_std: float | np.ndarray = 0.0
    tip_position: np.ndarray | None = None
    tip_position_std: float | np.ndarray = 0.0
    tip_rotation: np.ndarray | None = None
    tip_rotation_std: float | np.ndarray = 0.0

    def shape_measurement(self) -> dict[str, object]:
        """Keyword arguments of ``observer.ShapeMeasurement`` for this frame."""
        fields: dict[str, object] = {}
        if self.positions is not None:
            fields.update(
                arc_lengths=self.arc_lengths,
                positions=self.positions,
                position_std=self.position_std,
            )
        if self.curvatures is not None:
            fields.update(
                curvature_arc_lengths=self.curvature_arc_lengths,
                curvatures=self.curvatures,
                curvature_std=self.curvature_std,
            )
        if self.tip_position is not None:
            fields.update(tip_position=self.tip_position, tip_position_std=self.tip_position_std)
        if self.tip_rotation is not None:
            fields.update(tip_rotation=self.tip_rotation, tip_rotation_std=self.tip_rotation_std)
        return fields


@dataclass(frozen=True, eq=False)
class ContactTrack:
    """Contacts over the frames, padded to ``K`` slots with NaN (``truth/`` or ``estimate/``).

    Attributes:
        count: Contacts used in each frame, (F,); slots ``>= count[k]`` hold NaN.
        arc_lengths: Where each contact acts, from the base, (F, K) [m].
        positions: Contact positions in the base frame, (F, K, 3) [m].
        forces: Force of the environment on the catheter, base frame, (F, K, 3) [N].
        force_covariances: Covariance of the forces, (F, K, 3, 3) [N^2], or ``None``.
        arc_length_stds: Standard deviation of ``arc_lengths``, (F, K) [m], or ``None``.
        status: Status of each frame's estimate (``observer.EstimateStatus`` values), or
            ``None`` (truth).
        solve_times: Wall time of each frame's estimate, (F,) [s], or ``None``.
    """

    count: np.ndarray
    arc_lengths: np.ndarray
    positions: np.ndarray
    forces: np.ndarray
    force_covariances: np.ndarray | None = None
    arc_length_stds: np.ndarray | None = None
    status: np.ndarray | None = None
    solve_times: np.ndarray | None = None

    @property
    def total_force(self) -> np.ndarray:
        """Sum of the contact forces of each frame, (F, 3) [N] (zero without contacts)."""
        return np.nansum(self.forces, axis=1)


# ---------------------------------------------------------------------------- helpers
def _h5py() -> Any:
    try:
        import h5py
    except ImportError as error:
        raise ImportError('recordings need h5py: pip install "catheter-observer[data]"') from error
    return h5py


def catheter_from_yaml_text(text: object, source: str = "catheter") -> Catheter:
    """Build a catheter from YAML text with the safe loader of catheter files.

    The same rules as :meth:`models.Catheter.from_yaml`: at most ``MAX_YAML_BYTES``, no anchors
    or aliases, bounded nesting, plain data only.

    Raises:
        ParameterError: If the text is not a string, too long, not YAML, or does not describe
            a valid catheter (the message starts with ``source``).
    """
    import yaml

    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError:
            raise ParameterError(f"{source}: not UTF-8 text") from None
    if not isinstance(text, str):
        raise ParameterError(f"{source}: expected YAML text, got {type(text).__name__}")
    if len(text.encode("utf-8")) > MAX_YAML_BYTES:
        raise ParameterError(
            f"{source}: larger than {MAX_YAML_BYTES} bytes; a catheter description is a few kB"
        )
    try:
        data = yaml.load(text, Loader=_yaml_loader())  # noqa: S506 - a SafeLoader subclass
    except _RefusedYAML as error:
        raise ParameterError(f"{source}: {error}") from None
    except yaml.YAMLError as error:
        raise ParameterError(f"{source}: not valid YAML ({brief_text(str(error), 500)})") from None
    return Catheter.from_dict(data, source=source)


def _catheter_yaml(catheter: Catheter) -> str:
    import yaml

    return yaml.safe_dump(catheter.to_dict(), sort_keys=False)


def _text(value: object) -> object:
    if isinstance(value, bytes):
        return value.decode("utf-8", errors="replace")
    if isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "SOU":
        return _text(value[()])
    return value


# ---------------------------------------------------------------------------- reading
@dataclass(frozen=True)
class _Channel:
    """A per-frame dataset: its name, per-frame shape, unit factor and noise."""

    name: str
    shape: tuple[int, ...]
    scale: float
    std: float | np.ndarray


class _HDF5Reader:
    """Opening and validation helpers shared by the readers of HDF5 layouts (this module, trials).

    Errors are ``_error_type`` with the file name first; ``_open`` sets ``_file`` and ``_where``.
    """

    _error_type: type[ParameterError] = ParameterError

    def _open(self, path: str | os.PathLike) -> None:
        h5py = _h5py()
        if not isinstance(path, str | os.PathLike):
            raise self._error_type(f"path: expected a file path, got {type(path).__name__}")
        self.path = Path(path)
        self._where = brief_text(str(self.path), 300)
        if not self.path.is_file():
            raise self._error_type(f"{self._where}: no such file")
        try:
            self._file = h5py.File(self.path, "r")
        except OSError as error:
            raise self._error_type(
                f"{self._where}: not a readable HDF5 file (truncated or another format: {error})"
            ) from None

    def _error(self, message: str) -> ParameterError:
        return self._error_type(f"{self._where}: {message}")

    def _header(self, format_name: str, version_number: int, catheter_role: str) -> Catheter:
        """Check the root attributes ``format`` and ``version``; the catheter of ``catheter``.

        ``catheter_role`` says what the catheter is in this layout (for the message when the
        attribute is missing).
        """
        attrs = self._file.attrs
        if _text(attrs.get("format")) != format_name:
            raise self._error(
                f"attribute 'format': expected {format_name!r}, got {_text(attrs.get('format'))!r}"
            )
        version = attrs.get("version")
        if not isinstance(version, int | np.integer) or int(version) != version_number:
            raise self._error(f"attribute 'version': expected {version_number}, got {version!r}")
        if "catheter" not in attrs:
            raise self._error(f"attribute 'catheter': missing ({catheter_role} as YAML text)")
        try:
            return catheter_from_yaml_text(_text(attrs["catheter"]), "catheter")
        except ParameterError as error:
            raise self._error(f"attribute {error}") from None

    def _dataset(self, name: str, required: bool = True) -> Any:
        h5py = _h5py()
        try:
            item = self._file.get(name)
        except (OSError, RuntimeError, KeyError) as error:
            raise self._error(f"{name}: cannot be read (truncated file? {error})") from None
        if item is None:
            if required:
                raise self._error(f"{name}: missing (a required dataset)")
            return None
        if not isinstance(item, h5py.Dataset):
            raise self._error(f"{name}: expected a dataset, got a group")
        if item.dtype.kind not in "iuf":
            raise self._error(f"{name}: expected numbers, got dtype {item.dtype}")
        return item

    def _shape(self, name: str, item: Any, expected: tuple[int | None, ...]) -> None:
        shape = tuple(item.shape)
        if len(shape) != len(expected) or any(
            want is not None and got != want for got, want in zip(shape, expected, strict=True)
        ):
            pretty = "(" + ", ".join("?" if s is None else str(s) for s in expected) + ")"
            raise self._error(f"{name}: expected shape {pretty}, got {shape}")

    def _scale(self, name: str, item: Any, kind: str) -> float:
        units = _text(item.attrs.get("units", next(iter(UNITS[kind]))))
        if not isinstance(units, str) or units not in UNITS[kind]:
            allowed = ", ".join(repr(u) for u in UNITS[kind] if u)
            raise self._error(f"{name}: unknown units {units!r} (accepted: {allowed})")
        return UNITS[kind][units]

    def _read_all(self, name: str, item: Any) -> np.ndarray:
        try:
            values = np.asarray(item[()], dtype=float)
        except (OSError, RuntimeError) as error:
            raise self._error(f"{name}: cannot be read (truncated file? {error})") from None
        return values

    def _finite(self, name: str, values: np.ndarray, first: int = 0) -> None:
        bad = ~np.isfinite(values)
        if np.any(bad):
            where = np.argwhere(bad)[0]
            raise self._error(
                f"{name}: NaN or infinite value at frame {first + int(where[0])} "
                f"(index {tuple(int(i) for i in where)}); measurements must be finite"
            )

    def _std(self, name: str, item: Any, shapes: list[tuple[int, ...]], attribute: str) -> Any:
        if attribute not in item.attrs:
            raise self._error(f"{name}: missing attribute {attribute!r} (its noise, SI units)")
        try:
            std = np.asarray(item.attrs[attribute], dtype=float)
        except (TypeError, ValueError):
            raise self._error(f"{name}.attrs[{attribute!r}]: expected numbers") from None
        if std.shape not in [(), *shapes]:
            allowed = ", ".join(["()", *(str(s) for s in shapes)])
            raise self._error(
                f"{name}.attrs[{attribute!r}]: expected shape {allowed}, got {std.shape}"
            )
        if np.any(np.isnan(std)) or np.any(std <= 0.0):
            raise self._error(f"{name}.attrs[{attribute!r}]: expected values > 0, got {std}")
        return float(std) if std.shape == () else std


class Recording(_HDF5Reader):
    """A recording file opened for reading; validated on opening, frames streamed.

    Args:
        path: The HDF5 file.

    Attributes:
        path: The file.
        catheter: The catheter of the recording (from the ``catheter`` attribute).
        n_frames: Number of frames F.
        n_tendons: Number of tendons m.
        times: Frame times, (F,) [s], strictly increasing.
        arc_lengths: Tracked points, (N,) [m], or ``None``.
        curvature_arc_lengths: FBG gratings, (M,) [m], or ``None``.
        tension_source: ``"tensions"`` or ``"motor_current"``.

    Raises:
        RecordingError: If the file is missing, not HDF5 or truncated, an attribute or dataset
            is missing or has a wrong shape, a unit is unknown, the times are not finite and
            strictly increasing, or the catheter YAML does not validate.
    """

    _error_type = RecordingError

    def __init__(self, path: str | os.PathLike) -> None:
        self._open(path)
        try:
            self._validate()
        except Exception:
            self._file.close()
            raise

    # -- context manager
    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the file."""
        self._file.close()

    def _validate(self) -> None:
        self.catheter = self._header(FORMAT, VERSION, "the catheter")
        time = self._dataset("time")
        self._shape("time", time, (None,))
        scale = self._scale("time", time, "time")
        self.times = self._read_all("time", time) * scale
        self.n_frames = frames = len(self.times)
        if frames == 0:
            raise self._error("time: no frames")
        if not np.all(np.isfinite(self.times)):
            first = int(np.flatnonzero(~np.isfinite(self.times))[0])
            raise self._error(f"time: NaN or infinite value at frame {first}")
        steps = np.diff(self.times)
        if np.any(steps <= 0.0):
            first = int(np.flatnonzero(steps <= 0.0)[0])
            raise self._error(
                f"time: expected strictly increasing times, frame {first + 1} "
                f"({self.times[first + 1]:g} s) does not follow frame {first} "
                f"({self.times[first]:g} s)"
            )
        self.n_tendons = m = self.catheter.n_tendons
        self._channels: dict[str, _Channel] = {}
        self._tension_setup(frames, m)
        self.arc_lengths = self._arc_lengths("shape/arc_lengths", "shape/positions")
        if self.arc_lengths is not None:
            n = len(self.arc_lengths)
            self._channel("shape/positions", (frames, n, 3), "length", [(3,), (n, 3)])
        self.curvature_arc_lengths = self._arc_lengths(
            "shape/curvature_arc_lengths", "shape/curvatures"
        )
        if self.curvature_arc_lengths is not None:
            k = len(self.curvature_arc_lengths)
            self._channel("shape/curvatures", (frames, k, 2), "curvature", [(2,), (k, 2)])
        if self._dataset("tip/position", required=False) is not None:
            self._channel("tip/position", (frames, 3), "length", [(3,)])
        if self._dataset("tip/rotation", required=False) is not None:
            self._channel("tip/rotation", (frames, 3, 3), "rotation", [(3,)])
        if not any(name.startswith(("shape/", "tip/")) for name in self._channels):
            raise self._error(
                "no shape data: give shape/positions, shape/curvatures, tip/position or "
                "tip/rotation"
            )
        for group in ("truth", "estimate"):
            if group in self._file:
                self._track(group)

    def _tension_setup(self, frames: int, m: int) -> None:
        has_t = "tensions" in self._file
        has_i = "motor_current" in self._file
        if has_t == has_i:
            raise self._error(
                "tensions / motor_current: expected exactly one of them, got "
                + ("both" if has_t else "neither")
            )
        name = "tensions" if has_t else "motor_current"
        self.tension_source = name
        item = self._dataset(name)
        self._shape(name, item, (frames, m))
        kind = "force" if has_t else "current"
        scale: float | np.ndarray = self._scale(name, item, kind)
        relative = self._std(name, item, [(m,)], "relative_std")
        if has_i:
            # Tension from current (Yaftian et al.): T = K_t i / r, per motor.
            torque = self._std(name, item, [(m,)], "torque_constant")  # [N*m/A], > 0
            radius = self._std(name, item, [(m,)], "pulley_radius")  # [m], > 0
            scale = scale * np.broadcast_to(np.asarray(torque) / np.asarray(radius), (m,))
        self._tension_relative_std = np.broadcast_to(relative, (m,)).astype(float)
        self._channels["tensions"] = _Channel(name, (m,), scale, 0.0)  # type: ignore[arg-type]

    def _arc_lengths(self, name: str, data: str) -> np.ndarray | None:
        item = self._dataset(name, required=False)
        values = self._dataset(data, required=False)
        if (item is None) != (values is None):
            given, missing = (name, data) if values is None else (data, name)
            raise self._error(f"{missing}: missing (required with {given})")
        if item is None:
            return None
        self._shape(name, item, (None,))
        s = self._read_all(name, item) * self._scale(name, item, "length")
        self._finite(name, s[None])
        if len(s) == 0 or np.any(np.diff(s) <= 0.0):
            raise self._error(f"{name}: expected non-empty, strictly increasing arc lengths")
        length = self.catheter.length
        if s[0] < 0.0 or s[-1] > length * (1.0 + 1e-9):
            raise self._error(f"{name}: expected values in [0, {length:g}] m, got {s[0]:g}..")
        return np.minimum(s, length)

    def _channel(
        self, name: str, shape: tuple[int, ...], kind: str, std_shapes: list[tuple[int, ...]]
    ) -> None:
        item = self._dataset(name)
        self._shape(name, item, shape)
        self._channels[name] = _Channel(
            name, shape[1:], self._scale(name, item, kind), self._std(name, item, std_shapes, "std")
        )

    def _track(self, group: str) -> None:
        frames = self.n_frames
        count = self._dataset(f"{group}/count")
        self._shape(f"{group}/count", count, (frames,))
        arcs = self._dataset(f"{group}/arc_lengths")
        self._shape(f"{group}/arc_lengths", arcs, (frames, None))
        k = arcs.shape[1]
        self._shape(f"{group}/positions", self._dataset(f"{group}/positions"), (frames, k, 3))
        self._shape(f"{group}/forces", self._dataset(f"{group}/forces"), (frames, k, 3))
        for name, shape in [
            ("force_covariances", (frames, k, 3, 3)),
            ("arc_length_stds", (frames, k)),
            ("solve_times", (frames,)),
        ]:
            item = self._dataset(f"{group}/{name}", required=False)
            if item is not None:
                self._shape(f"{group}/{name}", item, shape)
        counts = self._read_all(f"{group}/count", count)
        if np.any(~np.isfinite(counts)) or np.any((counts < 0) | (counts > k)):
            raise self._error(f"{group}/count: expected integers in [0, {k}]")

    # -- public reading
    @property
    def tension_relative_std(self) -> np.ndarray:
        """Relative noise of the tensions, (m,) [-]."""
        return self._tension_relative_std.copy()

    @property
    def has_truth(self) -> bool:
        """Whether the file has a ``truth/`` group."""
        return "truth" in self._file

    @property
    def has_estimate(self) -> bool:
        """Whether the file has an ``estimate/`` group."""
        return "estimate" in self._file

    def read(self, name: str) -> np.ndarray:
        """A numeric dataset of the file, whole, as stored (e.g. ``"estimate/q"``).

        Raises:
            RecordingError: If it is missing, not numeric or cannot be read.
        """
        return self._read_all(name, self._dataset(name))

    def attributes(self, name: str) -> dict[str, Any]:
        """The attributes of a group or dataset (``""`` for the root), as plain values."""
        item = self._file[name] if name else self._file
        return {key: _text(value) for key, value in item.attrs.items()}

    def contact_track(self, group: str, start: int = 0, stop: int | None = None) -> ContactTrack:
        """The contacts of ``truth/`` or ``estimate/`` for frames ``start:stop`` (all by default).

        A whole track is a few hundred bytes per frame; read long recordings in blocks.

        Raises:
            RecordingError: If the group is absent or a value cannot be read.
        """
        if group not in ("truth", "estimate") or group not in self._file:
            raise self._error(f"{group}/: no such group in this recording")
        window = slice(start, stop)

        def read(name: str) -> np.ndarray | None:
            item = self._file[group].get(name)
            if item is None:
                return None
            try:
                return np.asarray(item[window], dtype=float)
            except (OSError, RuntimeError) as error:
                raise self._error(
                    f"{group}/{name}: cannot be read (truncated file? {error})"
                ) from None

        status = None
        if "status" in self._file[group]:
            status = np.array([_text(v) for v in self._file[group]["status"][window]], dtype=str)
        return ContactTrack(
            count=np.asarray(read("count"), dtype=int),
            arc_lengths=read("arc_lengths"),  # type: ignore[arg-type]  # required, validated
            positions=read("positions"),  # type: ignore[arg-type]
            forces=read("forces"),  # type: ignore[arg-type]
            force_covariances=read("force_covariances"),
            arc_length_stds=read("arc_length_stds"),
            status=status,
            solve_times=read("solve_times"),
        )

    def iter_frames(
        self, start: int = 0, stop: int | None = None, block: int = DEFAULT_BLOCK
    ) -> Iterator[Frame]:
        """Stream the frames, reading ``block`` frames of each dataset at a time.

        Args:
            start: First frame.
            stop: One past the last frame; ``None`` for all.
            block: Frames read at once (memory is proportional to it, not to F).

        Yields:
            The frames, in order, in SI units.

        Raises:
            RecordingError: If a value is NaN or infinite (naming the dataset and frame), or
                the file cannot be read.
        """
        stop = self.n_frames if stop is None else min(int(stop), self.n_frames)
        block = max(int(block), 1)
        ch = self._channels
        for first in range(int(start), stop, block):
            last = min(first + block, stop)
            data = {}
            for name, channel in ch.items():
                values = self._read_all(channel.name, self._file[channel.name][first:last])
                self._finite(channel.name, values, first)
                data[name] = values * channel.scale
            if np.any(data["tensions"] < 0.0):
                bad = int(np.argwhere(data["tensions"] < 0.0)[0][0])
                raise self._error(
                    f"{ch['tensions'].name}: negative value at frame {first + bad} "
                    "(tendons only pull)"
                )
            for j in range(last - first):
                yield self._frame(first + j, data, j)

    def _frame(self, index: int, data: dict[str, np.ndarray], j: int) -> Frame:
        ch = self._channels
        tensions = data["tensions"][j]
        fields: dict[str, Any] = {}
        if "shape/positions" in data:
            fields.update(
                arc_lengths=self.arc_lengths,
                positions=data["shape/positions"][j],
                position_std=ch["shape/positions"].std,
            )
        if "shape/curvatures" in data:
            fields.update(
                curvature_arc_lengths=self.curvature_arc_lengths,
                curvatures=data["shape/curvatures"][j],
                curvature_std=ch["shape/curvatures"].std,
            )
        if "tip/position" in data:
            fields.update(
                tip_position=data["tip/position"][j], tip_position_std=ch["tip/position"].std
            )
        if "tip/rotation" in data:
            fields.update(
                tip_rotation=data["tip/rotation"][j], tip_rotation_std=ch["tip/rotation"].std
            )
        return Frame(
            index=index,
            time=float(self.times[index]),
            tensions=tensions,
            # 1 mN floor: a zero tension still has a load cell's resolution.
            tension_std=self._tension_relative_std * tensions + 1e-3,
            **fields,
        )


# ---------------------------------------------------------------------------- writing
class RecordingWriter:
    """Writes a recording frame by frame (chunked datasets that grow; bounded memory).

    Args:
        path: The file to create (replaced if it exists).
        catheter: The catheter; written as YAML text in the ``catheter`` attribute.
        tension_relative_std: Relative noise of the tensions [-], scalar or (m,).
        arc_lengths: Arc lengths of the tracked points (N,) [m], or ``None``.
        position_std: Their noise per coordinate [m].
        curvature_arc_lengths: Arc lengths of the FBG gratings (M,) [m], or ``None``.
        curvature_std: Their noise [1/m].
        tip_position_std: Noise of the tip position [m]; ``None``: no tip position.
        tip_rotation_std: Noise of the tip orientation [rad]; ``None``: no tip rotation.
        truth_contacts: Slots K of ``truth/``; ``None``: no truth.

    Example:
        >>> with RecordingWriter("run.h5", catheter, 0.01, arc_lengths=s) as out:  # doctest: +SKIP
        ...     out.append(0.0, tensions, positions=p)
    """

    def __init__(
        self,
        path: str | os.PathLike,
        catheter: Catheter,
        tension_relative_std: float | np.ndarray,
        *,
        arc_lengths: np.ndarray | None = None,
        position_std: float = 1e-4,
        curvature_arc_lengths: np.ndarray | None = None,
        curvature_std: float = 0.05,
        tip_position_std: float | None = None,
        tip_rotation_std: float | None = None,
        truth_contacts: int | None = None,
    ) -> None:
        h5py = _h5py()
        if not isinstance(catheter, Catheter):
            raise RecordingError(f"catheter: expected a models.Catheter, got {catheter!r}")
        self.path = Path(path)
        self._file = file = h5py.File(self.path, "w")
        self.n_frames = 0
        m = catheter.n_tendons
        file.attrs["format"] = FORMAT
        file.attrs["version"] = VERSION
        file.attrs["catheter"] = _catheter_yaml(catheter)
        self._grow: dict[str, Any] = {}
        self._make("time", (), units="s")
        self._make("tensions", (m,), units="N", relative_std=tension_relative_std)
        if arc_lengths is not None:
            file.create_dataset("shape/arc_lengths", data=np.asarray(arc_lengths, dtype=float))
            n = len(arc_lengths)
            self._make("shape/positions", (n, 3), units="m", std=position_std)
        if curvature_arc_lengths is not None:
            s = np.asarray(curvature_arc_lengths, dtype=float)
            file.create_dataset("shape/curvature_arc_lengths", data=s)
            self._make("shape/curvatures", (len(s), 2), units="1/m", std=curvature_std)
        if tip_position_std is not None:
            self._make("tip/position", (3,), units="m", std=tip_position_std)
        if tip_rotation_std is not None:
            self._make("tip/rotation", (3, 3), std=tip_rotation_std)
        self._truth = truth_contacts
        if truth_contacts is not None:
            k = int(truth_contacts)
            self._make("truth/count", (), dtype="i4")
            self._make("truth/arc_lengths", (k,), units="m")
            self._make("truth/positions", (k, 3), units="m")
            self._make("truth/forces", (k, 3), units="N")

    def _make(self, name: str, shape: tuple[int, ...], dtype: str = "f8", **attrs: Any) -> None:
        chunk = max(1, min(1024, (1 << 16) // max(1, int(np.prod(shape)))))
        item = self._file.create_dataset(
            name, shape=(0, *shape), maxshape=(None, *shape), chunks=(chunk, *shape), dtype=dtype
        )
        for key, value in attrs.items():
            item.attrs[key] = value
        self._grow[name] = item

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the file."""
        self._file.close()

    def append(
        self,
        time: float,
        tensions: np.ndarray,
        *,
        positions: np.ndarray | None = None,
        curvatures: np.ndarray | None = None,
        tip_position: np.ndarray | None = None,
        tip_rotation: np.ndarray | None = None,
        truth: list[tuple[float, np.ndarray, np.ndarray]] | None = None,
    ) -> None:
        """Add a frame (SI units); give every dataset the writer was built with.

        Args:
            time: Frame time [s].
            tensions: Tensions (m,) [N].
            positions: Tracked points (N, 3) [m].
            curvatures: FBG curvatures (M, 2) [1/m].
            tip_position: Tip position (3,) [m].
            tip_rotation: Tip rotation (3, 3).
            truth: True contacts, each ``(arc_length [m], position (3,) [m], force (3,) [N])``.

        Raises:
            RecordingError: If a dataset of the layout is not given, or more true contacts
                than the writer's slots.
        """
        values: dict[str, Any] = {
            "time": time,
            "tensions": tensions,
            "shape/positions": positions,
            "shape/curvatures": curvatures,
            "tip/position": tip_position,
            "tip/rotation": tip_rotation,
        }
        if self._truth is not None:
            contacts = truth or []
            k = self._truth
            if len(contacts) > k:
                raise RecordingError(f"truth: {len(contacts)} contacts for {k} slots")
            arcs, points, forces = (
                np.full(k, np.nan),
                np.full((k, 3), np.nan),
                np.full((k, 3), np.nan),
            )
            for i, (s, p, f) in enumerate(contacts):
                arcs[i], points[i], forces[i] = s, p, f
            values.update(
                {
                    "truth/count": len(contacts),
                    "truth/arc_lengths": arcs,
                    "truth/positions": points,
                    "truth/forces": forces,
                }
            )
        index = self.n_frames
        for name, item in self._grow.items():
            if values.get(name) is None:
                raise RecordingError(f"{name}: the recording has this dataset; give it")
            item.resize(index + 1, axis=0)
            item[index] = values[name]
        self.n_frames += 1


def write_contact_track(file: Any, group: str, track: ContactTrack, **attrs: Any) -> None:
    """Write a :class:`ContactTrack` as ``group`` of an open h5py file (replacing it).

    Args:
        file: An ``h5py.File`` open for writing.
        group: ``"truth"`` or ``"estimate"``.
        track: The contacts.
        **attrs: Attributes of the group (for estimates: the observer's settings).
    """
    if group in file:
        del file[group]
    out = file.create_group(group)
    out.create_dataset("count", data=np.asarray(track.count, dtype="i4"))
    for name, values, units in [
        ("arc_lengths", track.arc_lengths, "m"),
        ("positions", track.positions, "m"),
        ("forces", track.forces, "N"),
        ("force_covariances", track.force_covariances, "N^2"),
        ("arc_length_stds", track.arc_length_stds, "m"),
        ("solve_times", track.solve_times, "s"),
    ]:
        if values is not None:
            out.create_dataset(name, data=np.asarray(values, dtype=float)).attrs["units"] = units
    if track.status is not None:
        strings = _h5py().string_dtype("utf-8")
        out.create_dataset("status", data=np.asarray(track.status, dtype=object), dtype=strings)
    for key, value in attrs.items():
        out.attrs[key] = value


def simulate_recording(
    path: str | os.PathLike,
    scenario: Any,
    *,
    rng: np.random.Generator,
    n_points: int = 16,
    n_gratings: int = 16,
    tip: bool = True,
    truth_contacts: int = 4,
    **noise: float,
) -> Path:
    """Simulate a scenario and save it as a recording, with its true contacts in ``truth/``.

    Runs ``scenario`` (:mod:`models.scenarios`) through its :class:`models.ContactSimulator`
    and reads every state with :func:`models.sensors.read_state`.

    Args:
        path: The file to write.
        scenario: A :class:`models.scenarios.Scenario` without insertion (a recording holds a
            fixed free length: the catheter's).
        rng: Random generator of the sensor noise.
        n_points: Tracked points, evenly spaced up to the tip.
        n_gratings: FBG gratings, at the middles of ``n_gratings`` equal spans.
        tip: Record the tip pose (an EM tracker).
        truth_contacts: Slots of ``truth/`` (contacts beyond are an error).
        **noise: Noise levels of :func:`models.sensors.read_state` (``position_std``, ...).

    Returns:
        The path written.

    Raises:
        RecordingError: If the scenario inserts or retracts the catheter.
    """
    from .sensors import read_state

    catheter = scenario.catheter
    length = catheter.length
    s = np.linspace(length / n_points, length, n_points)
    s_fbg = (np.arange(n_gratings) + 0.5) * length / n_gratings
    options: dict[str, float] = {
        "position_std": 1e-4,
        "curvature_std": 0.05,
        "tip_position_std": 1e-4,
        "tip_rotation_std": float(np.deg2rad(0.5)),
        "tension_relative_std": 0.01,
    }
    unknown = set(noise) - set(options)
    if unknown:
        raise RecordingError(f"noise: unknown level(s) {', '.join(sorted(unknown))}")
    options.update(noise)
    with RecordingWriter(
        path,
        catheter,
        options["tension_relative_std"],
        arc_lengths=s,
        position_std=options["position_std"],
        curvature_arc_lengths=s_fbg,
        curvature_std=options["curvature_std"],
        tip_position_std=options["tip_position_std"] if tip else None,
        tip_rotation_std=options["tip_rotation_std"] if tip else None,
        truth_contacts=truth_contacts,
    ) as out:
        for time, state in scenario.run():
            if state.insertion != 0.0:
                raise RecordingError(
                    f"scenario: inserts the catheter by {state.insertion:g} m at {time:g} s; a "
                    "recording holds the catheter's fixed length"
                )
            r = read_state(state, s, s_fbg, rng=rng, **options)  # type: ignore[arg-type]  # floats
            out.append(
                time,
                r.tensions,
                positions=r.positions,
                curvatures=r.curvatures,
                tip_position=r.tip_position if tip else None,
                tip_rotation=r.tip_rotation if tip else None,
                truth=[(c.arc_length, c.position, c.force) for c in state.contacts],
            )
    return Path(path)
