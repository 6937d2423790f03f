"""Physical description of a tendon-driven catheter: sections, tendons, YAML input/output.

The description holds what a user measures or reads in a data sheet, in SI units. It knows
nothing about discretization: :meth:`Catheter.discretize` turns it into a pseudo-rigid-body
chain (:class:`models.PRBChain`).

Conventions: arc length ``s`` runs from the clamped base (``s = 0``) to the tip (``s = length``);
the rest shape is straight along +z of the base frame; a tendon at angle ``a`` sits at
``offset * (cos a, sin a)`` in the cross-section and pulling it bends the catheter toward that
side.
"""

from __future__ import annotations

import functools
import math
import os
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ._validation import brief, brief_text, finite_float, nonnegative_float, positive_float
from .exceptions import ParameterError

__all__ = ["Catheter", "Section", "Tendon"]

#: Density of a polymer catheter shaft with filled lumens [kg/m^3] (Pebax/PTFE: 1000-1200).
DEFAULT_DENSITY = 1100.0

#: Relative tolerance on "the sections add up to the length" (rounding in data sheets).
_LENGTH_RTOL = 1e-9

#: Largest catheter description file read [bytes]: a description is a few kB; the limit is
#: checked before parsing, so a huge file costs neither memory nor time.
MAX_YAML_BYTES = 1 << 20

#: Deepest nesting of YAML collections accepted [-]: the schema needs 3 (mapping, list,
#: mapping); a deep document would exhaust the recursion of the YAML composer.
_MAX_YAML_DEPTH = 20

#: Longest file path echoed in an error message [characters].
_PATH_CHARACTERS = 300


@dataclass(frozen=True)
class Section:
    """A length of catheter with uniform stiffness.

    Attributes:
        length: Section length along the backbone [m].
        bending_stiffness: Flexural rigidity EI [N*m^2].
        torsional_stiffness: Torsional rigidity GJ [N*m^2].
        linear_density: Mass per unit length [kg/m]; ``None`` uses the catheter default
            (a solid cylinder of the outer diameter at 1100 kg/m^3). Only gravity uses it.
        name: Optional label (for example ``"shaft"`` or ``"tip"``).
    """

    length: float
    bending_stiffness: float
    torsional_stiffness: float
    linear_density: float | None = None
    name: str = ""

    def validated(self, where: str) -> Section:
        """Return a copy with checked, float-converted fields; ``where`` prefixes errors."""
        density = self.linear_density
        return Section(
            length=positive_float(self.length, f"{where}.length"),
            bending_stiffness=positive_float(self.bending_stiffness, f"{where}.bending_stiffness"),
            torsional_stiffness=positive_float(
                self.torsional_stiffness, f"{where}.torsional_stiffness"
            ),
            linear_density=None
            if density is None
            else nonnegative_float(density, f"{where}.linear_density"),
            name=_name(self.name, f"{where}.name"),
        )


@dataclass(frozen=True)
class Tendon:
    """A pull wire running in a channel from the base to its anchor.

    Attributes:
        offset: Distance of the channel from the backbone [m].
        angle: Angular position of the channel in the cross-section at the base [rad];
            0 is the +x side of the base frame.
        anchor: Arc length where the tendon is fixed to the catheter [m]; ``None`` = the tip.
        friction_coefficient: Coulomb friction coefficient between tendon and channel [-];
            tension decays along the tendon by the capstan law (see :mod:`models.tendons`).
        helix_pitch: Axial length of one turn of a helical channel [m]; ``None`` = straight.
        helix_start: Arc length where the helical part of the channel begins [m].
        name: Optional label.
    """

    offset: float
    angle: float = 0.0
    anchor: float | None = None
    friction_coefficient: float = 0.0
    helix_pitch: float | None = None
    helix_start: float = 0.0
    name: str = ""

    def validated(self, where: str, length: float, outer_radius: float) -> Tendon:
        """Return a copy with checked fields, the anchor resolved to an arc length."""
        offset = positive_float(self.offset, f"{where}.offset")
        if offset > outer_radius * (1.0 + _LENGTH_RTOL):
            raise ParameterError(
                f"{where}.offset: must be within the outer radius {outer_radius:g} m, "
                f"got {offset:g}"
            )
        anchor = length if self.anchor is None else positive_float(self.anchor, f"{where}.anchor")
        if anchor > length * (1.0 + _LENGTH_RTOL):
            raise ParameterError(
                f"{where}.anchor: must be within the catheter (0, {length:g}] m, got {anchor:g}"
            )
        pitch = self.helix_pitch
        return Tendon(
            offset=offset,
            angle=finite_float(self.angle, f"{where}.angle"),
            anchor=min(anchor, length),
            friction_coefficient=nonnegative_float(
                self.friction_coefficient, f"{where}.friction_coefficient"
            ),
            helix_pitch=None if pitch is None else positive_float(pitch, f"{where}.helix_pitch"),
            helix_start=nonnegative_float(self.helix_start, f"{where}.helix_start"),
            name=_name(self.name, f"{where}.name"),
        )

    def angle_at(self, arc_length: np.ndarray | float) -> np.ndarray:
        """Angular position of the channel at the given arc lengths [rad]."""
        s = np.asarray(arc_length, dtype=float)
        if self.helix_pitch is None:
            return np.full_like(s, self.angle)
        turns = np.maximum(s - self.helix_start, 0.0) / self.helix_pitch
        return self.angle + 2.0 * math.pi * turns

    def angle_rate_at(self, arc_length: np.ndarray | float) -> np.ndarray:
        """Rate of change of the channel angle along the arc length [rad/m]."""
        s = np.asarray(arc_length, dtype=float)
        if self.helix_pitch is None:
            return np.zeros_like(s)
        return np.where(s > self.helix_start, 2.0 * math.pi / self.helix_pitch, 0.0)


@dataclass(frozen=True)
class Catheter:
    """A tendon-driven catheter: sections from base to tip and the tendons that steer it.

    Construction validates everything and raises :class:`models.ParameterError` naming the
    offending field.

    Attributes:
        length: Total length from the clamped base to the tip [m].
        outer_diameter: Outer diameter [m].
        sections: Sections from base to tip; their lengths add up to ``length``.
        tendons: Tendons (possibly none).
        name: Optional label, used for file names of exports.

    Example:
        >>> cat = Catheter(
        ...     length=0.04, outer_diameter=3e-3,
        ...     sections=[Section(0.04, bending_stiffness=7.237e-4, torsional_stiffness=5.57e-4)],
        ...     tendons=[Tendon(offset=1.5e-3, angle=0.0), Tendon(offset=1.5e-3, angle=np.pi)],
        ... )
    """

    length: float
    outer_diameter: float
    sections: tuple[Section, ...]
    tendons: tuple[Tendon, ...] = field(default_factory=tuple)
    name: str = "catheter"

    def __post_init__(self) -> None:
        length = positive_float(self.length, "length")
        diameter = positive_float(self.outer_diameter, "outer_diameter")
        if isinstance(self.sections, Section) or not _is_sequence(self.sections):
            raise ParameterError(
                f"sections: expected a list of Section, got {brief(self.sections)}"
            )
        if len(self.sections) == 0:
            raise ParameterError("sections: at least one section is needed, got none")
        sections = []
        for i, section in enumerate(self.sections):
            if not isinstance(section, Section):
                raise ParameterError(f"sections[{i}]: expected a Section, got {brief(section)}")
            sections.append(section.validated(f"sections[{i}]"))
        total = sum(section.length for section in sections)
        if abs(total - length) > _LENGTH_RTOL * length:
            raise ParameterError(
                f"sections: lengths add up to {total:.9g} m but the catheter length is "
                f"{length:.9g} m"
            )
        if isinstance(self.tendons, Tendon) or not _is_sequence(self.tendons):
            raise ParameterError(f"tendons: expected a list of Tendon, got {brief(self.tendons)}")
        tendons = []
        for i, tendon in enumerate(self.tendons):
            if not isinstance(tendon, Tendon):
                raise ParameterError(f"tendons[{i}]: expected a Tendon, got {brief(tendon)}")
            tendons.append(tendon.validated(f"tendons[{i}]", length, 0.5 * diameter))
        object.__setattr__(self, "length", length)
        object.__setattr__(self, "outer_diameter", diameter)
        object.__setattr__(self, "sections", tuple(sections))
        object.__setattr__(self, "tendons", tuple(tendons))
        object.__setattr__(self, "name", _name(self.name, "name"))

    @property
    def n_tendons(self) -> int:
        """Number of tendons."""
        return len(self.tendons)

    @property
    def section_ends(self) -> np.ndarray:
        """Arc length at the distal end of each section [m], shape (n_sections,)."""
        ends = np.cumsum([section.length for section in self.sections])
        ends[-1] = self.length
        return ends

    def section_index(self, arc_length: np.ndarray | float) -> np.ndarray:
        """Index of the section containing each arc length (a boundary belongs to the distal)."""
        s = np.asarray(arc_length, dtype=float)
        return np.minimum(
            np.searchsorted(self.section_ends, s, side="right"), len(self.sections) - 1
        )

    def linear_density(self, index: int) -> float:
        """Mass per unit length of section ``index`` [kg/m]."""
        density = self.sections[index].linear_density
        if density is not None:
            return density
        return DEFAULT_DENSITY * math.pi * self.outer_diameter**2 / 4.0

    def discretize(self, n_links: int = 50, torsion: bool = True):  # noqa: ANN201
        """Build the pseudo-rigid-body chain of this catheter.

        Args:
            n_links: Number of rigid links (one elastic joint each).
            torsion: Give each joint a torsion degree of freedom besides its two bending ones.

        Returns:
            models.PRBChain: The chain, with its Pinocchio model.
        """
        from .chain import PRBChain

        return PRBChain(self, n_links=n_links, torsion=torsion)

    # ----------------------------------------------------------------------------- YAML I/O
    def to_dict(self) -> dict[str, Any]:
        """Plain-data form of the description (SI units), as written to YAML."""
        return {
            "name": self.name,
            "length": self.length,
            "outer_diameter": self.outer_diameter,
            "sections": [_dataclass_to_dict(section) for section in self.sections],
            "tendons": [_dataclass_to_dict(tendon) for tendon in self.tendons],
        }

    @classmethod
    def from_dict(cls, data: Any, source: str = "catheter description") -> Catheter:
        """Build a catheter from plain data (the YAML schema of :meth:`to_dict`).

        ``tendons`` may be omitted or ``[]`` for a catheter without tendons; any other value
        that is not a list is refused.

        Raises:
            ParameterError: Naming the missing, unknown or invalid field.
        """
        if not isinstance(data, dict):
            raise ParameterError(
                f"{source}: expected a mapping at the top level, got {brief(data)}"
            )
        _check_keys(data, {"length", "outer_diameter", "sections"}, {"name", "tendons"}, source)
        sections = data["sections"]
        if not isinstance(sections, list):
            raise ParameterError(f"{source}: sections: expected a list, got {brief(sections)}")
        tendons = data.get("tendons", [])
        if not isinstance(tendons, list):
            raise ParameterError(
                f"{source}: tendons: expected a list of tendons ([] or no field for none), "
                f"got {type(tendons).__name__} {brief(tendons)}"
            )
        try:
            return cls(
                length=data["length"],
                outer_diameter=data["outer_diameter"],
                sections=tuple(
                    _dataclass_from_dict(Section, item, f"{source}: sections[{i}]")
                    for i, item in enumerate(sections)
                ),
                tendons=tuple(
                    _dataclass_from_dict(Tendon, item, f"{source}: tendons[{i}]")
                    for i, item in enumerate(tendons)
                ),
                name=data.get("name", "catheter"),
            )
        except ParameterError as error:
            message = str(error)
            if message.startswith(source):
                raise
            raise ParameterError(f"{source}: {message}") from None

    @classmethod
    def from_yaml(cls, path: str | os.PathLike) -> Catheter:
        """Load a catheter description from a YAML file (SI units, UTF-8).

        The file is read as plain data: it may not exceed :data:`MAX_YAML_BYTES` (checked
        before parsing), nest deeper than the schema needs, or use anchors and aliases
        (``&name``, ``*name``), whose expansion could grow a small file into gigabytes.
        Floats may be written as in YAML 1.2 (``7e-4`` as well as ``7.0e-4``).

        Raises:
            ParameterError: If the path is not a path, the file is missing, too large, not
                UTF-8 or not valid YAML, or a field is missing, unknown or invalid; the
                message names the file and the field.
        """
        import yaml

        if not isinstance(path, str | os.PathLike):
            raise ParameterError(
                f"path: expected a file path (str or pathlib.Path), got "
                f"{type(path).__name__} {brief(path)}"
            )
        path = Path(path)
        shown = brief_text(str(path), _PATH_CHARACTERS)
        try:
            with path.open("rb") as file:
                raw = file.read(MAX_YAML_BYTES + 1)
        except (OSError, ValueError) as error:
            raise ParameterError(f"{shown}: cannot read the catheter file ({error})") from error
        if len(raw) > MAX_YAML_BYTES:
            raise ParameterError(
                f"{shown}: larger than {MAX_YAML_BYTES} bytes; a catheter description is a few kB"
            )
        try:
            text = raw.decode("utf-8-sig")
        except UnicodeDecodeError as error:
            raise ParameterError(
                f"{shown}: not UTF-8 text (byte 0x{raw[error.start]:02x} at offset {error.start})"
            ) from None
        try:
            data = yaml.load(text, Loader=_yaml_loader())  # noqa: S506 - a SafeLoader subclass
        except _RefusedYAML as error:
            raise ParameterError(f"{shown}: {error}") from None
        except yaml.YAMLError as error:
            raise ParameterError(
                f"{shown}: not valid YAML ({brief_text(str(error), 500)})"
            ) from None
        return cls.from_dict(data, source=shown)

    def to_yaml(self, path: str | Path) -> None:
        """Write the description to a YAML file that :meth:`from_yaml` reads back."""
        import yaml

        header = "# Catheter description, SI units (m, N*m^2, rad, kg/m).\n"
        Path(path).write_text(
            header + yaml.safe_dump(self.to_dict(), sort_keys=False), encoding="utf-8"
        )


def _is_sequence(value: object) -> bool:
    return isinstance(value, list | tuple)


def _name(value: object, where: str) -> str:
    if not isinstance(value, str):
        raise ParameterError(
            f"{where}: expected a string, got {type(value).__name__} {brief(value)}"
        )
    return str(value)


class _RefusedYAML(Exception):
    """A YAML construct that catheter files may not use (the message says which)."""


#: YAML 1.2 floats (``7e-4``, ``1.5e3``), which YAML 1.1 and PyYAML read as strings.
_YAML12_FLOAT = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$")


@functools.cache
def _yaml_loader() -> type:
    """The safe YAML loader for catheter files: no anchors or aliases, bounded nesting.

    Built on first use, so that yaml is imported only by the YAML I/O.
    """
    import yaml

    class Loader(yaml.SafeLoader):
        depth = 0

        def compose_node(self, parent, index):  # noqa: ANN001, ANN202
            event = self.peek_event()
            if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
                raise _RefusedYAML(
                    "YAML anchors and aliases (&name, *name) are not accepted in a catheter "
                    f"file (line {event.start_mark.line + 1}); write the values out"
                )
            if self.depth >= _MAX_YAML_DEPTH:
                raise _RefusedYAML(
                    f"nested deeper than {_MAX_YAML_DEPTH} levels (line "
                    f"{event.start_mark.line + 1}); a catheter file needs 3"
                )
            self.depth += 1
            try:
                return super().compose_node(parent, index)
            finally:
                self.depth -= 1

    Loader.add_implicit_resolver("tag:yaml.org,2002:float", _YAML12_FLOAT, list("-+0123456789."))
    return Loader


def _dataclass_to_dict(item: Any) -> dict[str, Any]:
    return {f.name: getattr(item, f.name) for f in fields(item)}


def _dataclass_from_dict(kind: type, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise ParameterError(f"{where}: expected a mapping, got {brief(data)}")
    names = {f.name for f in fields(kind)}
    required = {
        f.name
        for f in fields(kind)
        if f.default is f.default_factory  # both MISSING: no default
    }
    _check_keys(data, required, names - required, where)
    return kind(**data)


def _check_keys(data: dict, required: set[str], optional: set[str], where: str) -> None:
    for key in data:
        if not isinstance(key, str):
            raise ParameterError(
                f"{where}: field names must be strings, got {type(key).__name__} {brief(key)}"
            )
    missing = sorted(required - data.keys())
    if missing:
        raise ParameterError(f"{where}: missing field(s) {', '.join(missing)}")
    unknown = sorted(set(data) - required - optional)
    if unknown:
        allowed = ", ".join(sorted(required | optional))
        raise ParameterError(f"{where}: unknown field(s) {', '.join(unknown)} (allowed: {allowed})")
