"""URDF export of a pseudo-rigid-body chain.

The URDF holds what URDF can hold: the kinematic tree (three revolute joints per elastic joint:
bending about x, bending about y, torsion about z; two without torsion), link inertias,
visual cylinders, and fixed frames for the tip and the tendon anchors. Joint stiffness
and tendon routing cannot be expressed in URDF; they travel in the catheter description
(:class:`models.Catheter`), so the file contains no tags that other tools would reject.

Link names: ``base``; ``link_<k>`` for the rigid body after elastic joint ``k``;
``link_<k>_x`` / ``link_<k>_y`` between the revolute joints of one elastic joint (points with a
nominal, negligible inertia, see :data:`POINT_LINK_MASS`); ``tip``; ``tendon_<j>_anchor``. Joint
names: ``joint_<k>_x``, ``joint_<k>_y``, ``joint_<k>_z``.

The statics never read the URDF inertias: gravity is the weight of :attr:`PRBChain.link_masses`
applied at each link's centre (:mod:`models.statics`, :mod:`models.symbolic`). The inertias are
there for tools that simulate the dynamics of the file (MuJoCo, Drake, PyBullet).
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import TYPE_CHECKING
from xml.sax.saxutils import quoteattr

from .exceptions import ParameterError

if TYPE_CHECKING:
    from .chain import PRBChain

__all__ = ["POINT_LINK_INERTIA", "POINT_LINK_MASS", "chain_to_urdf", "export_presets"]

#: Joint range written to the URDF [rad]: wide enough never to bind (a single PRB joint of a
#: sensible discretization bends by far less than pi), but finite as URDF requires.
_JOINT_LIMIT = math.pi

#: Characters outside XML 1.0's Char production (control characters, surrogates, U+FFFE/F).
_NOT_XML = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")

#: Mass of each of the two links between the revolute joints of one elastic joint [kg]. Physically
#: they are points without mass, but simulators refuse moving bodies without inertia: MuJoCo wants
#: a mass >= mjMINVAL = 1e-15 kg and inertia eigenvalues >= mjEPS = 1e-14 kg*m^2, absolute floors
#: that a share of the link's own mass (1e-9 of it: 3e-15 kg, 4e-21 kg*m^2) falls below. 1e-12 kg
#: is 3e-7 of the lightest preset link at 50 links (3.1e-6 kg) and sits on the joint axes.
POINT_LINK_MASS = 1e-12

#: Principal moments of the same links [kg*m^2], twice MuJoCo's floor: 1.1 % of the smallest
#: principal moment of a preset link at 50 links (1.8e-12 kg*m^2), and far less of the distal
#: chain that each joint but the last ones turns. A sphere's inertia: the same about every axis.
POINT_LINK_INERTIA = 2e-14


def _fmt(value: float) -> str:
    return f"{value:.12g}"


def _xyz(x: float, y: float, z: float) -> str:
    return f"{_fmt(x)} {_fmt(y)} {_fmt(z)}"


def _exact(value: float) -> str:
    """A float with the 17 significant digits that read back to the same double."""
    return f"{value:.17g}"


def _inertial(mass: float, centre_z: float, ixx: float, izz: float) -> str:
    """Inertial block: mass [kg] at ``(0, 0, centre_z)`` [m], principal moments [kg*m^2]."""
    return (
        "    <inertial>\n"
        f'      <origin xyz="{_xyz(0.0, 0.0, centre_z)}" rpy="0 0 0"/>\n'
        f'      <mass value="{_fmt(mass)}"/>\n'
        f'      <inertia ixx="{_fmt(ixx)}" ixy="0" ixz="0" iyy="{_fmt(ixx)}" iyz="0" '
        f'izz="{_fmt(izz)}"/>\n'
        "    </inertial>\n"
    )


def _cylinder_inertial(mass: float, length: float, radius: float) -> str:
    """Inertial block of a solid cylinder along z whose base is at the link origin."""
    ixx = mass * (3.0 * radius**2 + length**2) / 12.0
    izz = 0.5 * mass * radius**2
    return _inertial(mass, 0.5 * length, ixx, izz)


def _point_link(name: str) -> str:
    """A link between two revolute joints of one elastic joint: see :data:`POINT_LINK_MASS`."""
    return (
        f'  <link name="{name}">\n'
        + _inertial(POINT_LINK_MASS, 0.0, POINT_LINK_INERTIA, POINT_LINK_INERTIA)
        + "  </link>\n"
    )


def _robot_name(name: str) -> str:
    """The catheter's name as a quoted XML attribute value (quotes and markup escaped).

    Raises:
        ParameterError: If the name holds a character that XML 1.0 cannot represent.
    """
    bad = _NOT_XML.search(name)
    if bad is not None:
        raise ParameterError(
            f"catheter name: expected characters XML can hold, got {name!r} "
            f"(U+{ord(bad.group()):04X} at {bad.start()})"
        )
    return quoteattr(name)


def _visual(length: float, radius: float, material: str) -> str:
    return (
        "    <visual>\n"
        f'      <origin xyz="{_xyz(0.0, 0.0, 0.5 * length)}" rpy="0 0 0"/>\n'
        f'      <geometry><cylinder radius="{_fmt(radius)}" length="{_fmt(length)}"/></geometry>\n'
        f'      <material name="{material}"/>\n'
        "    </visual>\n"
    )


def chain_to_urdf(chain: PRBChain) -> str:
    """Return the URDF document of a chain as a string (deterministic, reproducible)."""
    catheter = chain.catheter
    radius = 0.5 * catheter.outer_diameter
    n_sections = len(catheter.sections)
    out = [
        '<?xml version="1.0"?>\n',
        "<!-- Generated by models.urdf from the catheter description; do not edit. -->\n",
        f"<robot name={_robot_name(catheter.name)}>\n",
    ]
    for i in range(n_sections):
        shade = 0.35 + 0.5 * i / max(n_sections - 1, 1)
        out.append(
            f'  <material name="section_{i}"><color rgba="{_fmt(shade)} 0.45 0.85 1"/></material>\n'
        )
    base_length = chain.joint_arc_lengths[0]
    out.append('  <link name="base">\n')
    out.append(_visual(base_length, radius, f"section_{catheter.section_index(0.0)}"))
    out.append("  </link>\n")
    axes = ("x", "y", "z")[: chain.dof_per_joint]
    axis_vectors = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}
    parent = "base"
    for k in range(chain.n_links):
        # The elastic joint sits at the midpoint of segment k; its parent link ends there. Its
        # offset is written exactly, so that Pinocchio's model is the chain's to the bit.
        offset = float(chain.joint_offsets[k])
        for a, axis in enumerate(axes):
            child = f"link_{k}" if a == len(axes) - 1 else f"link_{k}_{axis}"
            out.append(f'  <joint name="joint_{k}_{axis}" type="revolute">\n')
            out.append(f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n')
            out.append(f'    <origin xyz="0 0 {_exact(offset) if a == 0 else 0}" rpy="0 0 0"/>\n')
            out.append(f'    <axis xyz="{axis_vectors[axis]}"/>\n')
            out.append(
                f'    <limit lower="{_fmt(-_JOINT_LIMIT)}" upper="{_fmt(_JOINT_LIMIT)}" '
                'effort="1000" velocity="1000"/>\n'
            )
            out.append("  </joint>\n")
            if child != f"link_{k}":
                out.append(_point_link(child))
            parent = child
        length = chain.link_lengths[k]
        mass = chain.link_masses[k]
        section = int(catheter.section_index(chain.link_midpoints[k]))
        out.append(f'  <link name="link_{k}">\n')
        out.append(_cylinder_inertial(mass, length, radius))
        out.append(_visual(length, radius, f"section_{section}"))
        out.append("  </link>\n")
    last = chain.n_links - 1
    out.append('  <joint name="tip_joint" type="fixed">\n')
    out.append(f'    <parent link="link_{last}"/>\n    <child link="tip"/>\n')
    out.append(f'    <origin xyz="0 0 {_exact(chain.link_lengths[last])}" rpy="0 0 0"/>\n')
    out.append('  </joint>\n  <link name="tip"/>\n')
    for j, tendon in enumerate(catheter.tendons):
        anchor = tendon.anchor
        assert anchor is not None  # Catheter resolves it to an arc length
        link = int(chain.link_index(anchor))
        along = anchor - chain.joint_arc_lengths[link]
        angle = float(tendon.angle_at(anchor))
        out.append(f'  <joint name="tendon_{j}_anchor_joint" type="fixed">\n')
        out.append(f'    <parent link="link_{link}"/>\n    <child link="tendon_{j}_anchor"/>\n')
        x, y = tendon.offset * math.cos(angle), tendon.offset * math.sin(angle)
        out.append(f'    <origin xyz="{_xyz(x, y, along)}" rpy="0 0 0"/>\n')
        out.append(f'  </joint>\n  <link name="tendon_{j}_anchor"/>\n')
    out.append("</robot>\n")
    return "".join(out)


#: Links per preset in the URDF files shipped in ``urdf/``.
SHIPPED_LINKS = 50


def export_presets(directory: str | Path, n_links: int = SHIPPED_LINKS) -> list[Path]:
    """Write ``<preset>.urdf`` and its catheter description ``<preset>.yaml`` for every preset.

    The URDF holds the kinematics; the YAML holds stiffness and tendon routing, which URDF
    cannot. ``python -m models.urdf urdf/`` regenerates the files shipped with the project.
    """
    from .presets import PRESETS

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, make in PRESETS.items():
        catheter = make()
        written.append(catheter.discretize(n_links).to_urdf(directory / f"{name}.urdf"))
        catheter.to_yaml(directory / f"{name}.yaml")
        written.append(directory / f"{name}.yaml")
    return written


if __name__ == "__main__":
    import sys

    for path in export_presets(sys.argv[1] if len(sys.argv) > 1 else "urdf"):
        print(path)
