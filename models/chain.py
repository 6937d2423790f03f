r"""Pseudo-rigid-body (PRB) chain: discretization of a catheter into rigid links and elastic joints.

Scheme (midpoint lumping). The length is cut into ``n_links`` segments whose boundaries include
every section end and every tendon anchor; within each stretch between such breakpoints the
segments have equal length. Segment :math:`k` of length :math:`h_k` is lumped into one elastic
joint at its midpoint :math:`m_k`, with joint stiffness

.. math::

    K_k = \mathrm{diag}(EI_k, EI_k, GJ_k) / h_k

acting on the joint strain :math:`\psi_k` (:mod:`models.strain`), which equals
:math:`h_k u` for a segment of constant curvature :math:`u`. Rigid links join consecutive
midpoints; the first joint sits :math:`h_0/2` from the clamped base and the last link ends at the
tip, :math:`h_{n-1}/2` beyond the last joint. Lumping at midpoints is the midpoint rule for the
integral of curvature, so positions converge to the continuous (Kirchhoff) rod with second order
in the link length (the measured orders are in ``docs/convergence.md``). Putting the joints at
the segment ends instead would make the chain first order.

Each link carries the mass of the rod between its end midpoints (for gravity only).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Sequence
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ._validation import finite_array
from .catheter import Catheter
from .exceptions import ModelTooLargeError, ParameterError

__all__ = ["PRBChain"]

#: Breakpoints closer than this fraction of the length are merged (they are the same point).
_MERGE_RTOL = 1e-9
#: Working memory of one statics solve per link and tendon, with margin [bytes]: the strain
#: derivatives, tendon Hessians, tangent generators and block factors are a few hundred
#: doubles per link (measured peak about 10 kB per link at 2 tendons; ``benchmarks/statics.py``).
_BYTES_PER_LINK = 16_000
_BYTES_PER_LINK_TENDON = 2_000
#: Pinocchio's ``Data`` holds third-order tensors of the coordinates (about 64 nv^3 bytes in
#: all, measured: 4.2 GB at nv = 400).
_PINOCCHIO_BYTES_PER_NV3 = 64
#: Pinocchio's URDF parser recurses once per joint; deep chains overflow its stack.
_PINOCCHIO_MAX_JOINTS = 3000
#: Share of the available memory one allocation may take.
_MEMORY_SHARE = 0.5


def available_memory() -> int:
    """Physical memory available to this process now [bytes] (0 if it cannot be read)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 0


def _check_memory(needed: float, what: str, advice: str) -> None:
    """Raise :class:`ModelTooLargeError` if ``needed`` bytes would not fit."""
    available = available_memory()
    if available and needed > _MEMORY_SHARE * available:
        raise ModelTooLargeError(
            f"{what} needs about {needed / 1e9:.3g} GB, more than half of the "
            f"{available / 1e9:.3g} GB available; {advice}"
        )


class PRBChain:
    """Constant structure of the PRB model of a catheter: links, joint stiffness, tendon routing.

    Build it with :meth:`models.Catheter.discretize`. The chain holds no per-solve state; the
    statics solver and the equilibria it returns own their buffers (Pinocchio's model/data split).

    Attributes:
        catheter: The physical description.
        n_links: Number of rigid links (= elastic joints).
        dof_per_joint: 3 with torsion, 2 without.
        nv: Number of joint coordinates (``n_links * dof_per_joint``).
        segment_bounds: Arc lengths of the segment boundaries, shape (n_links + 1,) [m].
        segment_lengths: Segment lengths :math:`h_k`, shape (n_links,) [m].
        joint_arc_lengths: Arc length of each elastic joint (segment midpoint) [m].
        link_lengths: Length of each rigid link, from its joint to the next (or the tip) [m].
        joint_stiffness: Diagonal joint stiffness per joint, shape (n_links, 3) [N*m/rad]
            (bending x, bending y, torsion).
        tendon_crosses: Whether tendon ``j`` runs through segment ``k``, (n_tendons, n_links).
        tendon_offsets: Channel position in the joint frame at each segment midpoint,
            (n_tendons, n_links, 3) [m] (third component 0).
        tendon_angle_rates: Rate of the channel angle (helical channels), (n_tendons, n_links)
            [rad/m].
        model: The ``pinocchio.Model`` built from the URDF of this chain.
    """

    def __init__(self, catheter: Catheter, n_links: int = 50, torsion: bool = True) -> None:
        if not isinstance(catheter, Catheter):
            raise ParameterError(f"catheter: expected a Catheter, got {type(catheter).__name__}")
        if isinstance(n_links, bool) or not isinstance(n_links, int | np.integer):
            raise ParameterError(f"n_links: expected an integer, got {n_links!r}")
        if n_links < 1:
            raise ParameterError(f"n_links: must be >= 1, got {n_links}")
        if not isinstance(torsion, bool | np.bool_):
            raise ParameterError(f"torsion: expected True or False, got {torsion!r}")
        _check_memory(
            float(n_links) * (_BYTES_PER_LINK + _BYTES_PER_LINK_TENDON * catheter.n_tendons),
            f"a chain of {n_links} links",
            "use fewer links",
        )
        self.catheter = catheter
        self.torsion = bool(torsion)
        self.dof_per_joint = 3 if self.torsion else 2
        bounds, self._breakpoints = self._segment_bounds(catheter, int(n_links))
        self.n_links = len(bounds) - 1
        self.nv = self.n_links * self.dof_per_joint
        self.segment_bounds = bounds
        self.segment_lengths = np.diff(bounds)
        self.joint_arc_lengths = 0.5 * (bounds[:-1] + bounds[1:])
        ends = np.append(self.joint_arc_lengths[1:], catheter.length)
        self.link_lengths = ends - self.joint_arc_lengths
        self.link_midpoints = 0.5 * (ends + self.joint_arc_lengths)
        section = catheter.section_index(self.joint_arc_lengths)
        ei = np.array([catheter.sections[i].bending_stiffness for i in section])
        gj = np.array([catheter.sections[i].torsional_stiffness for i in section])
        self.joint_stiffness = np.column_stack([ei, ei, gj]) / self.segment_lengths[:, None]
        self.link_masses = self._link_masses()
        self._route_tendons()
        self._weight_cache: dict[bytes, np.ndarray] = {}
        self._arc_length_cache: dict[bytes, np.ndarray] = {}
        # The caches are the chain's only mutable state; the lock makes one chain safe to
        # share between threads (everything else a query computes lives in its own arrays).
        self._cache_lock = threading.Lock()
        #: Pinocchio joint id of each link's frame, as Python ints (for fast lookups).
        self.link_joint_ids = [int(i) for i in self.link_joint_id(np.arange(self.n_links))]
        for array in (
            self.segment_bounds,
            self.segment_lengths,
            self.joint_arc_lengths,
            self.link_lengths,
            self.joint_stiffness,
        ):
            array.setflags(write=False)

    # ------------------------------------------------------------------ discretization
    @staticmethod
    def _segment_bounds(catheter: Catheter, n_links: int) -> tuple[np.ndarray, np.ndarray]:
        length = catheter.length
        points = [0.0, length, *catheter.section_ends, *(t.anchor for t in catheter.tendons)]
        breaks: list[float] = []
        for point in sorted(points):
            if not breaks or point - breaks[-1] > _MERGE_RTOL * length:
                breaks.append(point)
        breaks[-1] = length
        stretches = np.diff(breaks)
        if n_links < len(stretches):
            raise ParameterError(
                f"n_links: need at least {len(stretches)} links to resolve the section ends and "
                f"tendon anchors, got {n_links}"
            )
        # Largest-remainder apportionment, at least one segment per stretch.
        share = stretches / length * n_links
        counts = np.maximum(np.floor(share).astype(int), 1)
        while counts.sum() > n_links:
            counts[np.argmax(np.where(counts > 1, counts - share, -np.inf))] -= 1
        while counts.sum() < n_links:
            counts[np.argmax(share - counts)] += 1
        pieces = [
            np.linspace(start, stop, count + 1)[:-1]
            for start, stop, count in zip(breaks[:-1], breaks[1:], counts, strict=True)
        ]
        return np.append(np.concatenate(pieces), length), np.array(breaks[:-1])

    def _link_masses(self) -> np.ndarray:
        catheter = self.catheter
        ends = np.append(self.joint_arc_lengths, catheter.length)
        masses = np.empty(self.n_links)
        for k in range(self.n_links):
            masses[k] = self._integrate_density(ends[k], ends[k + 1])
        return masses

    def _integrate_density(self, start: float, stop: float) -> float:
        catheter = self.catheter
        lower = np.concatenate([[0.0], catheter.section_ends[:-1]])
        total = 0.0
        for i, (a, b) in enumerate(zip(lower, catheter.section_ends, strict=True)):
            overlap = max(0.0, min(b, stop) - max(a, start))
            total += overlap * catheter.linear_density(i)
        return total

    def _route_tendons(self) -> None:
        tendons = self.catheter.tendons
        n_t, n = len(tendons), self.n_links
        tol = _MERGE_RTOL * self.catheter.length
        self.tendon_crosses = np.zeros((n_t, n), dtype=bool)
        self.tendon_offsets = np.zeros((n_t, n, 3))
        self.tendon_angle_rates = np.zeros((n_t, n))
        self.tendon_friction = np.array([t.friction_coefficient for t in tendons], dtype=float)
        for j, tendon in enumerate(tendons):
            assert tendon.anchor is not None  # Catheter resolves it to an arc length
            self.tendon_crosses[j] = self.segment_bounds[1:] <= tendon.anchor + tol
            angle = tendon.angle_at(self.joint_arc_lengths)
            self.tendon_offsets[j, :, 0] = tendon.offset * np.cos(angle)
            self.tendon_offsets[j, :, 1] = tendon.offset * np.sin(angle)
            self.tendon_angle_rates[j] = tendon.angle_rate_at(self.joint_arc_lengths)
        self.tendon_mask = self.tendon_crosses.astype(float)
        self.tendon_offset_squares = np.sum(self.tendon_offsets**2, axis=-1)
        for array in (
            self.tendon_crosses,
            self.tendon_offsets,
            self.tendon_angle_rates,
            self.tendon_mask,
            self.tendon_offset_squares,
        ):
            array.setflags(write=False)

    # ------------------------------------------------------------------ queries
    def link_index(self, arc_length: np.ndarray | float) -> np.ndarray:
        """Index of the rigid link carrying each arc length; -1 for the fixed base stub.

        A point exactly at a joint belongs to the distal link (it moves with it either way).
        """
        s = np.asarray(arc_length, dtype=float)
        return np.searchsorted(self.joint_arc_lengths, s, side="right") - 1

    def curvature_weights(self, arc_lengths: np.ndarray) -> np.ndarray:
        """Matrix (N, n_links) interpolating joint curvatures to arc lengths.

        Linear between the two nearest joints of the same stretch (the part between two
        breakpoints: section ends and tendon anchors), extrapolated linearly toward the
        stretch's ends; constant in a stretch with a single joint.
        """
        s = np.asarray(arc_lengths, dtype=float)
        # Measurements ask for the same arc lengths frame after frame: keep the last few.
        key = s.tobytes()
        cached = self._weight_cache.get(key)
        if cached is not None:
            return cached
        weights = self._curvature_weights(s)
        weights.setflags(write=False)
        with self._cache_lock:
            if len(self._weight_cache) >= 8:
                self._weight_cache.pop(next(iter(self._weight_cache)))
            self._weight_cache[key] = weights
        return weights

    def _curvature_weights(self, s: np.ndarray) -> np.ndarray:
        nodes = self.joint_arc_lengths
        stretch = np.searchsorted(self._breakpoints, nodes, side="right") - 1
        s_stretch = np.clip(np.searchsorted(self._breakpoints, s, side="right") - 1, 0, None)
        s_stretch = np.minimum(s_stretch, stretch[-1])
        first = np.searchsorted(stretch, s_stretch, side="left")
        last = np.searchsorted(stretch, s_stretch, side="right") - 1
        weights = np.zeros((len(s), self.n_links))
        rows = np.arange(len(s))
        single = first == last
        weights[rows[single], first[single]] = 1.0
        multi = ~single
        i = np.clip(np.searchsorted(nodes, s[multi]) - 1, first[multi], last[multi] - 1)
        t = (s[multi] - nodes[i]) / (nodes[i + 1] - nodes[i])
        weights[rows[multi], i] = 1.0 - t
        weights[rows[multi], i + 1] = t
        return weights

    def check_arc_lengths(self, arc_lengths: object, name: str = "arc_lengths") -> np.ndarray:
        """Validate arc lengths: finite, 1-D (or scalar), within [0, L]; return an (N,) array.

        The result is read-only. Float arrays that passed before are recognised by content,
        so that a shape queried at the same points frame after frame is checked only once.
        """
        key = None
        if isinstance(arc_lengths, np.ndarray) and arc_lengths.dtype == np.float64:
            key = arc_lengths.tobytes() + bytes([arc_lengths.ndim])
            cached = self._arc_length_cache.get(key)
            if cached is not None:
                return cached
        checked = self._check_arc_lengths(arc_lengths, name)
        checked.setflags(write=False)
        if key is not None:
            with self._cache_lock:
                if len(self._arc_length_cache) >= 64:
                    self._arc_length_cache.clear()
                self._arc_length_cache[key] = checked
        return checked

    def _check_arc_lengths(self, arc_lengths: object, name: str) -> np.ndarray:
        ndim = np.ndim(arc_lengths)  # type: ignore[arg-type]  # any input; checked below
        s = np.atleast_1d(finite_array(arc_lengths, name, [None] * ndim))
        if s.ndim != 1:
            raise ParameterError(f"{name}: expected a scalar or a 1-D array, got shape {s.shape}")
        length = self.catheter.length
        bad = (s < 0.0) | (s > length * (1.0 + _MERGE_RTOL))
        if np.any(bad):
            raise ParameterError(
                f"{name}: must lie in [0, {length:g}] m (the catheter), got {s[bad][0]:g}"
            )
        return np.minimum(s, length)

    def check_tensions(self, tensions: object) -> np.ndarray:
        """Validate proximal tendon tensions: one finite value >= 0 per tendon [N]."""
        n_t = self.catheter.n_tendons
        tension = finite_array(tensions, "tensions", [None])
        if tension.shape != (n_t,):
            raise ParameterError(
                f"tensions: expected {n_t} values (one per tendon), got {tension.shape[0]}"
            )
        if np.any(tension < 0.0):
            raise ParameterError(f"tensions: must be >= 0 N (tendons only pull), got {tension}")
        return tension

    def joint_slice(self, joint: int) -> slice:
        """Indices in q of the coordinates of elastic joint ``joint``."""
        return slice(joint * self.dof_per_joint, (joint + 1) * self.dof_per_joint)

    def link_joint_id(self, link: np.ndarray | int) -> np.ndarray:
        """Pinocchio joint id whose frame is the frame of rigid link ``link``."""
        return (np.asarray(link) + 1) * self.dof_per_joint

    # ------------------------------------------------------------------ URDF and Pinocchio
    def urdf_string(self) -> str:
        """The URDF document of this chain."""
        from .urdf import chain_to_urdf

        return chain_to_urdf(self)

    def to_urdf(self, path: str | Path) -> Path:
        """Write the URDF of this chain to ``path`` and return the path."""
        path = Path(path)
        path.write_text(self.urdf_string(), encoding="utf-8")
        return path

    @cached_property
    def model(self):  # noqa: ANN201 - pinocchio.Model
        """The ``pinocchio.Model`` of the chain, parsed from its URDF.

        The library's own kinematics do not need it (:func:`models.kinematics.chain_kinematics`
        computes the same quantities in O(n) memory); it is there for Pinocchio's algorithms.

        Raises:
            ModelTooLargeError: For chains deeper than Pinocchio's URDF parser can take.
        """
        import pinocchio as pin

        if self.nv > _PINOCCHIO_MAX_JOINTS:
            raise ModelTooLargeError(
                f"a Pinocchio model of {self.nv} joints is deeper than its URDF parser can take "
                f"(at most {_PINOCCHIO_MAX_JOINTS}); the library's own statics and kinematics "
                "need no Pinocchio model, use them, or fewer links"
            )
        model = pin.buildModelFromXML(self.urdf_string())
        if model.nv != self.nv:
            raise ParameterError(f"URDF parsed to {model.nv} DoF, expected {self.nv}")
        model.gravity.linear = np.zeros(3)
        return model

    @cached_property
    def joint_offsets(self) -> np.ndarray:
        """Offset of each elastic joint along its parent link's z axis, (n_links,) [m].

        The first joint sits half a segment from the clamp; each later one a link length
        beyond the previous (the URDF writes the same numbers exactly, to 17 digits).
        """
        offsets = np.concatenate([self.joint_arc_lengths[:1], self.link_lengths[:-1]])
        offsets.setflags(write=False)
        return offsets

    def scratch_data(self):  # noqa: ANN201 - pinocchio.Data
        """A ``pinocchio.Data`` of :attr:`model`, created once, for Pinocchio's algorithms.

        Not used by the library itself, and not for use from several threads. Its buffers grow
        as the cube of the coordinates (about 4 GB at 400), so large chains refuse it.

        Raises:
            ModelTooLargeError: If it would not fit in memory.
        """
        data = self.__dict__.get("_scratch_data")
        if data is None:
            _check_memory(
                _PINOCCHIO_BYTES_PER_NV3 * float(self.nv) ** 3,
                f"a pinocchio.Data of {self.nv} coordinates",
                "use the library's own kinematics (models.Configuration) or fewer links",
            )
            data = self.__dict__["_scratch_data"] = self.model.createData()
        return data

    def check_dense(self, count: int, what: str) -> None:
        """Refuse ``count`` dense (nv, nv) arrays that would not fit in memory.

        Raises:
            ModelTooLargeError: Naming ``what`` and the memory it needs.
        """
        _check_memory(
            8.0 * count * float(self.nv) ** 2,
            f"{what} ({self.nv} x {self.nv})",
            "use the structured solves (Equilibrium.solve_tangent) or fewer links",
        )

    def neutral(self) -> np.ndarray:
        """Straight rest configuration (all joint angles zero), shape (nv,)."""
        return np.zeros(self.nv)

    # ------------------------------------------------------------------ statics
    def solve_statics(
        self,
        tensions: Sequence[float] | np.ndarray,
        loads: Sequence = (),
        *,
        gravity: Sequence[float] | np.ndarray | None = None,
        q0: np.ndarray | None = None,
        **options: Any,
    ):  # noqa: ANN201 - models.Equilibrium
        """Solve the large-deflection equilibrium; see :class:`models.StaticsSolver`.

        Args:
            tensions: Proximal tendon tensions, one per tendon [N].
            loads: External point loads (:class:`models.PointLoad`).
            gravity: Gravity acceleration in the base frame [m/s^2], e.g. ``(0, 0, -9.81)``;
                ``None`` for no gravity.
            q0: Initial guess of the joint angles [rad] (default: straight).
            **options: Solver options (``tolerance``, ``max_iterations``).

        Returns:
            models.Equilibrium: The converged equilibrium.

        Raises:
            ConvergenceError: If no equilibrium was found.
        """
        from .statics import StaticsSolver

        solver = StaticsSolver(self, **options)
        return solver.solve(tensions, loads, gravity=gravity, q0=q0)

    def __repr__(self) -> str:
        return (
            f"PRBChain({self.catheter.name!r}, n_links={self.n_links}, "
            f"torsion={self.torsion}, nv={self.nv})"
        )
