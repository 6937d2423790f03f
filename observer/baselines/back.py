r"""Back et al. 2016: multi-section kinematic model and tip force from tip position + tensions.

Back, Lindenroth, Karim, Althoefer, Rhode, Liu, "New kinematic multi-section model for catheter
contact force estimation and steering", IROS 2016. The tip is cut into sections of length ds
(50 of 1.125 mm, Sec. II-A). Under tension alone it bends in one plane, at the angle of the
net tendon pull (Eq. 1-2), each section by the moment of the tension (Eq. 3-5) reduced by the
channel friction accumulated from the base (Eq. 11-12), compressed along its axis and stiffened
by the helix (Eq. 13-14):

.. math::

    d\theta_n = \frac{(F_t - F_{k,n-1})\, r\, ds}{E_n I}, \qquad
    F_{k,n} = \frac{d\theta_n EI}{L_n\, ds} \mu^k + F_{k,n-1}, \qquad
    E_n = E_i\, e^{F_t ds / GA}, \qquad ds_n = ds - \frac{F_t\, ds}{GA}

An external load is applied to the shape made by the tension (Sec. II-D, Fig. 6): each section
proximal to the load turns by the moment :math:`(P_e - P_n) \times F_e` computed on that
shape, bending by EI and twisting by GJ (Eq. 17-19), and shears by :math:`F_e ds / GA`
(Eq. 15, 20). The tip force then follows from the measured tip position (Eq. 22-23): its
direction is the tip's displacement from the tension-only tip, :math:`\vec P_d = P_m - P_t`,
and its magnitude scales a small probe force :math:`u \hat F_c` by the displacement that
probe makes, :math:`F_c = \hat F_c\, u\, |P_d| / |P_f|`.

Choices the paper leaves open, and what this implementation does:

- Eq. 1-2 for any tendon layout: the net pull is :math:`\sum_j T_j (\cos a_j, \sin a_j)`
  (for the four cardinal tendons exactly :math:`(F_1 - F_2, F_3 - F_4)`); the bending plane
  contains the base axis and that direction. The friction of Eq. 11 uses the section's
  bending angle :math:`d\theta_n` and :math:`L_n` = the arc length from the first section.
- Eq. 17-19 in 3D: the load's rotation of each section is the rotation vector of its moment
  (bending part over EI, twisting part over GJ) in the section's tension-shape frame, added to
  the tension's bending; this is the paper's sum of angles without the sign rule of Eq. 17.
- Eq. 14 and 16 as printed: their exponents carry a length (ds, L(s) in m); for the presets
  they are below 1e-4 and change the modulus by less than 0.01 %. A = the cross-section
  area :math:`\pi D^2 / 4`, G = GJ / J of the catheter description.
- Eq. 23: :math:`|P_d| / |P_f|` is the ratio of the lengths; u = 5 mN (the paper: u < 0.01).
- A tip contact (the paper's setting, Sec. III-B); the model accepts loads anywhere
  (:meth:`BackModel.shape`), the estimate only at the tip.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from models import Catheter

from ..exceptions import InputError
from ._checks import MethodLimitError, array, positive, scalar

__all__ = ["BackEstimate", "BackEstimator", "BackModel", "BackShape"]


@dataclass(frozen=True)
class BackShape:
    """Section positions and frames of the multi-section model.

    Attributes:
        arc_lengths: Nominal arc length of each section end, (n + 1,) [m] (0 = base).
        positions: Section end positions in the base frame, (n + 1, 3) [m].
        rotations: Section frames, section to base, (n + 1, 3, 3).
    """

    arc_lengths: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray

    @property
    def tip_position(self) -> np.ndarray:
        """Tip position in the base frame [m], (3,)."""
        return self.positions[-1].copy()


def _rotations(vectors: np.ndarray) -> np.ndarray:
    """Rotation matrices of rotation vectors (n, 3) -> (n, 3, 3) (Rodrigues)."""
    angle = np.linalg.norm(vectors, axis=1)
    safe = np.where(angle < 1e-14, 1.0, angle)
    k = vectors / safe[:, None]
    K = np.zeros((len(vectors), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    sine, versine = np.sin(angle)[:, None, None], (1.0 - np.cos(angle))[:, None, None]
    return np.eye(3) + sine * K + versine * (K @ K)


class BackModel:
    """Back et al.'s multi-section model of a tendon-driven tip (Eq. 1-21).

    Args:
        catheter: One uniform section (the helical tip) and tendons at one radial offset.
        n_sections: Number of sections (the paper: 50).
        tension_dependent_modulus: Apply Eq. 14 and 16 (helix stiffening).
    """

    def __init__(
        self, catheter: Catheter, n_sections: int = 50, tension_dependent_modulus: bool = True
    ) -> None:
        if not isinstance(catheter, Catheter):
            raise InputError(f"catheter: expected a models.Catheter, got {type(catheter).__name__}")
        if len(catheter.sections) != 1:
            raise MethodLimitError(
                f"BackModel: the model is one uniform tip, {catheter.name!r} has "
                f"{len(catheter.sections)} sections"
            )
        if catheter.n_tendons == 0:
            raise MethodLimitError(f"BackModel: {catheter.name!r} has no tendons")
        if any(t.anchor is not None and t.anchor < catheter.length for t in catheter.tendons):
            raise MethodLimitError("BackModel: every tendon must be anchored at the tip")
        if isinstance(n_sections, bool) or not isinstance(n_sections, int) or n_sections < 2:
            raise InputError(f"n_sections: expected an integer >= 2, got {n_sections!r}")
        self.catheter = catheter
        self.n_sections = n_sections
        self.modulus_model = bool(tension_dependent_modulus)
        section = catheter.sections[0]
        self.ds = catheter.length / n_sections  # [m]
        self.bending_stiffness = section.bending_stiffness  # E_i I [N*m^2]
        self.torsional_stiffness = section.torsional_stiffness  # [N*m^2]
        diameter = catheter.outer_diameter
        self.area = np.pi * diameter**2 / 4.0  # [m^2]
        self.shear_modulus = section.torsional_stiffness / (np.pi * diameter**4 / 32.0)  # [Pa]
        self.offset = float(np.mean([t.offset for t in catheter.tendons]))  # r [m]
        self.directions = np.array([[np.cos(t.angle), np.sin(t.angle)] for t in catheter.tendons])
        self.friction = float(np.mean([t.friction_coefficient for t in catheter.tendons]))
        self.arc_lengths = self.ds * np.arange(n_sections + 1)

    def check_tensions(self, tensions: object) -> np.ndarray:
        """Validate tensions: one per tendon, finite, >= 0 [N]."""
        T = array(tensions, "tensions", [self.catheter.n_tendons])
        if np.any(T < 0.0):
            raise InputError(f"tensions: expected values >= 0 N, got {T.tolist()}")
        return T

    def _tension_bending(self, tensions: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Bending axis (3,), section angles (n,) [rad] and net pull [N] (Eq. 1-5, 11-14)."""
        pull = tensions @ self.directions  # (F_tx, F_ty), Eq. 1
        magnitude = float(np.hypot(*pull))
        if magnitude < 1e-15:
            return np.array([0.0, 1.0, 0.0]), np.zeros(self.n_sections), 0.0
        toward = np.array([pull[0], pull[1], 0.0]) / magnitude  # Eq. 2
        axis = np.cross([0.0, 0.0, 1.0], toward)
        ga = self.shear_modulus * self.area
        stiffness = self.bending_stiffness
        if self.modulus_model:
            stiffness = stiffness * np.exp(magnitude * self.ds / ga)  # Eq. 14
        angles = np.empty(self.n_sections)
        friction = 0.0  # F_k [N]
        for n in range(self.n_sections):
            moment = max(magnitude - friction, 0.0) * self.offset  # Eq. 12
            angles[n] = moment * self.ds / stiffness  # Eq. 5
            along = self.ds * (n + 1)  # L(s) [m]
            friction += angles[n] * stiffness / (along * self.ds) * self.friction  # Eq. 11
        return axis, angles, magnitude

    def shape(
        self, tensions: object, load_arc_length: float | None = None, load: object = None
    ) -> BackShape:
        """The shape under tensions [N] and optionally one point load [N] at an arc length [m].

        The load is in the base frame; it acts on the tension shape (Sec. II-D).
        """
        T = self.check_tensions(tensions)
        axis, angles, pull = self._tension_bending(T)
        ga = self.shear_modulus * self.area
        step = self.ds - pull * self.ds / ga  # Eq. 13
        # A planar bend about a fixed axis: the section frames are rotations by the running
        # angle beta (Eq. 8), and each section steps along its end tangent (Eq. 9-10).
        beta = np.concatenate([[0.0], np.cumsum(angles)])
        rotations = _rotations(beta[:, None] * axis)
        positions = np.concatenate(
            [np.zeros((1, 3)), np.cumsum(step * rotations[1:, :, 2], axis=0)]
        )
        if load is None:
            return BackShape(self.arc_lengths, positions, rotations)
        force = array(load, "load", [3])
        s_e = scalar(load_arc_length, "load_arc_length", low=0.0, high=self.catheter.length)
        return self._loaded(angles, axis, step, positions, rotations, force, s_e, pull)

    def _loaded(self, angles, axis, step, positions, rotations, force, s_e, pull):  # noqa: ANN001, ANN202, PLR0913
        """Eq. 15-21: the load's moments on the tension shape, added section by section."""
        contact = np.array([np.interp(s_e, self.arc_lengths, positions[:, k]) for k in range(3)])
        ga = self.shear_modulus * self.area
        stiffness = np.array([self.bending_stiffness, self.bending_stiffness, 0.0])
        stiffness[2] = self.torsional_stiffness
        if self.modulus_model:
            bending = np.exp(pull * self.ds / ga + np.linalg.norm(force) * self.arc_lengths / ga)
        else:
            bending = np.ones(self.n_sections + 1)
        turns = angles[:, None] * axis  # tension bending of each section (local frame)
        shears = np.zeros((self.n_sections, 3))
        s = self.arc_lengths[:-1]
        loaded = s < s_e
        moments = np.cross(contact - positions[:-1][loaded], force)  # M_e, base frame [N*m]
        local = np.einsum("nji,nj->ni", rotations[:-1][loaded], moments)
        k = stiffness * np.column_stack([bending[:-1][loaded]] * 2 + [np.ones(loaded.sum())])
        lever = np.minimum(self.ds, s_e - s[loaded])[:, None]
        turns[loaded] += local * lever / k
        shears[loaded] = force * self.ds / ga  # Eq. 15, 20
        increments = _rotations(turns)
        new_rotations = np.empty_like(rotations)
        new_rotations[0] = np.eye(3)
        for n in range(self.n_sections):
            new_rotations[n + 1] = new_rotations[n] @ increments[n]
        steps = step * new_rotations[1:, :, 2] + shears
        new_positions = np.concatenate([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
        return BackShape(self.arc_lengths, new_positions, new_rotations)


@dataclass(frozen=True)
class BackEstimate:
    """A tip force from the tip position and the tensions.

    Attributes:
        force: Estimated tip force in the base frame [N], (3,).
        displacement: Measured minus tension-only tip position, :math:`P_d` [m], (3,).
        solve_time: Time of the estimate [s].
    """

    force: np.ndarray
    displacement: np.ndarray
    solve_time: float


class BackEstimator:
    """Back et al.'s tip force estimate (Eq. 22-23) on :class:`BackModel`.

    Args:
        catheter: As for :class:`BackModel`.
        probe_force: The scaled-down force u [N] (the paper: u < 0.01).
        **model_options: Passed to :class:`BackModel`.
    """

    def __init__(self, catheter: Catheter, probe_force: float = 0.005, **model_options) -> None:  # noqa: ANN003
        self.model = BackModel(catheter, **model_options)
        self.probe_force = positive(probe_force, "probe_force")

    def estimate(self, tip_position: object, tensions: object) -> BackEstimate:
        """Tip force from the measured tip position [m], (3,), and the tensions [N].

        Raises:
            InputError: On wrong shapes, NaN, negative tensions.
        """
        start = time.perf_counter()
        measured = array(tip_position, "tip_position", [3])
        model = self.model
        free = model.shape(tensions)
        displacement = measured - free.tip_position  # P_d, Eq. 22
        distance = float(np.linalg.norm(displacement))
        if distance < 1e-12:
            return BackEstimate(np.zeros(3), displacement, time.perf_counter() - start)
        direction = displacement / distance
        length = model.catheter.length
        probed = model.shape(tensions, length, self.probe_force * direction)
        moved = float(np.linalg.norm(probed.tip_position - free.tip_position))  # |P_f|
        force = direction * self.probe_force * distance / moved  # Eq. 23
        return BackEstimate(force, displacement, time.perf_counter() - start)
