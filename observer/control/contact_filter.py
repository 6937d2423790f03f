r"""The observer's contacts filtered across frames: each a low-passed, covariance-weighted track.

In closed loop the contact observer's estimates move from frame to frame by more than their
stated covariance (a ``poor_fit`` fit of a model that differs from the plant; ghost contacts
that absorb the misfit; frames whose fit did not converge and are not used). A controller
that takes each frame's contacts as they are sees its linearization jump with them: a body
contact that blinks in and out changes the tip's response to the tendons by its compliance.
:class:`ContactTracker` keeps each contact as a track (arc length and force, with their
variances) and folds every used frame into it by a Kalman update per track, the force a
random walk,

.. math::

    P^- = P + Q, \qquad K = P^- (P^- + R)^{-1}, \qquad f = f + K (z - f), \qquad
    P = (I - K) P^-,

with :math:`R` the estimate's force covariance, scaled by its :math:`\chi^2/\nu` when the
fit is poor and floored at ``force_std`` (the covariance of a misfitting model does not
include the misfit), and :math:`Q = (\sigma\, \Delta t / \tau)^2 I` so that a measurement of
the floor's noise is folded in with a gain of about :math:`\Delta t / \tau` (``time_constant``
:math:`\tau`). Measurements are matched to tracks by arc length (nearest within ``gate``; two
contacts of one frame closer than ``gate`` are one load, their forces summed). A used frame
that shows no contact near a track measures zero force there; through frames that are not
used the tracks are held, their forces decaying with ``hold_time``. A new contact starts from
zero force, so a ghost of one frame barely enters.

Each track also keeps the scatter of its estimates about it: the running mean (over
``scatter_time``) of the squared innovation of the force's magnitude, :math:`(|z| -
|f^-|)^2`, reported as :attr:`TrackedContact.force_scatter`. The track's covariance says how
well the filter knows the mean force; the scatter says how far a frame's force strays from
it (the plant's own force moving between frames, and the estimates' noise), which is what a
force limit on the plant must leave room for.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._checks import number
from ..estimate import Contact, ContactEstimate

__all__ = ["ContactSmoothing", "ContactTracker", "TrackedContact"]

#: Tracks whose force falls below this are dropped [N].
_DROP_FORCE = 1e-3


@dataclass(frozen=True)
class ContactSmoothing:
    """Settings of the contact filter (:class:`ContactTracker`).

    Attributes:
        time_constant: Time over which a contact's force follows a step of its estimate [s],
            > 0 (about: the gain is ``dt / time_constant`` on estimates at the noise floor).
        force_std: Floor of the estimates' force standard deviation [N], > 0: what the
            frame-to-frame scatter of the estimates is, whatever their covariance states.
        gate: Largest arc-length distance between a track and an estimated contact that
            are the same contact [m], > 0.
        hold_time: Time constant of the decay of the forces through frames that are not
            used [s], > 0. Long: a contact does not go away because the observer's frame
            failed, and the force limit stands on the held force (deep in the vessel's arch
            up to 4 frames in 10 do not converge; a 0.2 s decay took a fifth off a body contact's
            force there).
        report_force: Tracks whose force is below this are kept but not reported [N], >= 0
            (once reported, until below half of it):
            they cannot be told from the estimates' scatter, and a controller that held a
            wall there would predict the catheter several times stiffer than it is (a ghost
            contact of a few millinewtons near the tip, held, cut the tip's predicted
            response to the bending tendon tenfold in the vessel benchmark).
        scatter_time: Time over which a track's force scatter is averaged [s], > 0.
    """

    time_constant: float = 0.05
    force_std: float = 0.02
    gate: float = 4e-3
    hold_time: float = 1.0
    report_force: float = 0.02
    scatter_time: float = 0.25

    def __post_init__(self) -> None:
        number(self.time_constant, "time_constant", low=0.0, low_open=True, unit="[s]")
        number(self.force_std, "force_std", low=0.0, low_open=True, unit="[N]")
        number(self.gate, "gate", low=0.0, low_open=True, unit="[m]")
        number(self.hold_time, "hold_time", low=0.0, low_open=True, unit="[s]")
        number(self.report_force, "report_force", low=0.0, unit="[N]")
        number(self.scatter_time, "scatter_time", low=0.0, low_open=True, unit="[s]")


@dataclass
class TrackedContact(Contact):
    """A filtered contact (:class:`ContactTracker`): an estimate's contact and its scatter.

    Attributes:
        force_scatter: RMS of the frames' force magnitudes about the track's, over the last
            ``scatter_time`` [N] (module docstring); ``force_std`` until the track has seen
            a second frame.
    """

    force_scatter: float = 0.0


@dataclass
class _Track:
    """One filtered contact: its place and force, with their (co)variances."""

    arc_length: float
    arc_variance: float
    position: np.ndarray
    force: np.ndarray
    covariance: np.ndarray
    surface: int | None = None
    #: Running mean of the squared innovations of the force's magnitude [N^2].
    scatter: float = 0.0
    matched: bool = field(default=False, repr=False)
    reported: bool = field(default=False, repr=False)


@dataclass
class _Measurement:
    """One frame's contact (or a merged group of them) with its effective covariance."""

    arc_length: float
    arc_variance: float
    position: np.ndarray
    force: np.ndarray
    covariance: np.ndarray
    surface: int | None


class ContactTracker:
    """Filters the contacts of the observer's estimates across frames (module docstring).

    Args:
        settings: The filter's settings.
        dt: Frame period [s], > 0.
    """

    def __init__(self, settings: ContactSmoothing, dt: float) -> None:
        self.settings = settings
        self.dt = number(dt, "dt", low=0.0, low_open=True, unit="[s]")
        s = settings
        self._floor = s.force_std**2 * np.eye(3)  # [N^2]
        self._process = (s.force_std * dt / s.time_constant) ** 2 * np.eye(3)  # [N^2]
        # Arc lengths: the same relative gain, on a 1 mm floor.
        self._arc_floor = (1e-3) ** 2  # [m^2]
        self._arc_process = self._arc_floor * (dt / s.time_constant) ** 2  # [m^2]
        self._decay = float(np.exp(-dt / s.hold_time))
        self._scatter_gain = min(1.0, dt / s.scatter_time)
        # The steady-state variance of a track measured every frame at the floor: the prior
        # of a new track (its force starts at zero with it).
        self._initial = self._steady_variance(s.force_std**2, self._process[0, 0])
        self._tracks: list[_Track] = []

    @staticmethod
    def _steady_variance(r: float, q: float) -> float:
        """Posterior variance of a scalar random walk measured every step (Riccati)."""
        prior = 0.5 * (q + np.sqrt(q * q + 4.0 * q * r))
        return prior * r / (prior + r)

    def reset(self) -> None:
        """Forget every track."""
        self._tracks = []

    def update(self, estimate: ContactEstimate | None) -> list[TrackedContact]:
        """Fold one frame in; the filtered contacts above ``report_force``, most proximal first.

        Args:
            estimate: The frame's estimate if it is used, ``None`` if not (not converged,
                ill-conditioned, no observer this frame): the tracks are held and decay.
        """
        if estimate is not None and not np.isfinite(_misfit(estimate)):
            estimate = None  # no usable covariance: held like a frame that is not used
        if estimate is None:
            for track in self._tracks:
                track.matched = False
                track.force = self._decay * track.force
                track.covariance = track.covariance + self._process
        else:
            self._fold(self._measurements(estimate))
        self._tracks = [
            t for t in self._tracks if float(np.linalg.norm(t.force)) >= _DROP_FORCE or t.matched
        ]
        self._tracks.sort(key=lambda t: t.arc_length)
        return [
            TrackedContact(
                arc_length=t.arc_length,
                position=t.position.copy(),
                force=t.force.copy(),
                force_covariance=t.covariance.copy(),
                arc_length_std=float(np.sqrt(t.arc_variance)),
                surface=t.surface,
                force_scatter=float(np.sqrt(t.scatter)),
            )
            for t in self._tracks
            if self._reported(t)
        ]

    # ----------------------------------------------------------------------- internals
    def _reported(self, track: _Track) -> bool:
        """Whether a track is reported: above ``report_force``, then until below half of it.

        The hysteresis keeps a contact near the threshold from blinking in and out.
        """
        norm = float(np.linalg.norm(track.force))
        threshold = self.settings.report_force * (0.5 if track.reported else 1.0)
        track.reported = norm >= threshold
        return track.reported

    def _measurements(self, estimate: ContactEstimate) -> list[_Measurement]:
        """The frame's contacts with effective covariances, those closer than the gate merged."""
        scale = _misfit(estimate)
        found: list[_Measurement] = []
        for contact in sorted(estimate.contacts, key=lambda c: c.arc_length):
            force = np.asarray(contact.force, dtype=float)
            covariance = np.asarray(contact.force_covariance, dtype=float)
            if not (np.all(np.isfinite(force)) and np.all(np.isfinite(covariance))):
                continue  # no information in it
            covariance = 0.5 * (covariance + covariance.T) * scale
            covariance = covariance + self._floor
            arc_std = float(contact.arc_length_std)
            arc_variance = (arc_std**2 if np.isfinite(arc_std) else np.inf) + self._arc_floor
            measured = _Measurement(
                float(contact.arc_length),
                arc_variance,
                np.asarray(contact.position, dtype=float),
                force,
                covariance,
                contact.surface,
            )
            if found and measured.arc_length - found[-1].arc_length < self.settings.gate:
                found[-1] = _merged(found[-1], measured)
            else:
                found.append(measured)
        return found

    def _fold(self, measurements: list[_Measurement]) -> None:
        """Match the measurements to the tracks (nearest first) and update every track."""
        for track in self._tracks:
            track.matched = False
        pairs = sorted(
            (abs(t.arc_length - m.arc_length), i, j)
            for i, t in enumerate(self._tracks)
            for j, m in enumerate(measurements)
        )
        used_tracks: set[int] = set()
        used_measurements: set[int] = set()
        for distance, i, j in pairs:
            if distance > self.settings.gate:
                break
            if i in used_tracks or j in used_measurements:
                continue
            used_tracks.add(i)
            used_measurements.add(j)
            self._correct(self._tracks[i], measurements[j])
        for i, track in enumerate(self._tracks):
            if i not in used_tracks:  # a used frame without it: zero force measured there
                self._correct_force(track, np.zeros(3), self._floor)
        for j, m in enumerate(measurements):
            if j not in used_measurements:
                track = _Track(
                    m.arc_length,
                    m.arc_variance,
                    m.position.copy(),
                    np.zeros(3),
                    (self._initial - self._process[0, 0]) * np.eye(3),
                    m.surface,
                    scatter=self.settings.force_std**2,
                )
                self._correct(track, m, new=True)
                self._tracks.append(track)

    def _correct(self, track: _Track, m: _Measurement, new: bool = False) -> None:
        """Kalman update of a track's force and arc length by a matched measurement.

        ``new``: the track starts with this measurement (its zero force is no prediction, so
        the jump to the first force is no scatter).
        """
        gain = self._correct_force(track, m.force, m.covariance, scatter=not new)
        prior = track.arc_variance + self._arc_process
        k = prior / (prior + m.arc_variance)
        track.arc_length += k * (m.arc_length - track.arc_length)
        track.arc_variance = (1.0 - k) * prior
        # The point follows at the force's mean gain (it only places the contact).
        share = float(np.trace(gain)) / 3.0
        track.position = track.position + share * (m.position - track.position)
        track.surface = m.surface
        track.matched = True

    def _correct_force(
        self, track: _Track, z: np.ndarray, R: np.ndarray, scatter: bool = True
    ) -> np.ndarray:
        """Kalman update of a track's force by ``z`` [N] of covariance ``R``; the gain.

        ``scatter``: also fold the innovation of the force's magnitude into the track's scatter.
        """
        if scatter:
            innovation = float(np.linalg.norm(z)) - float(np.linalg.norm(track.force))
            track.scatter += self._scatter_gain * (innovation * innovation - track.scatter)
        prior = track.covariance + self._process
        gain = np.linalg.solve((prior + R).T, prior.T).T  # prior (prior + R)^-1
        track.force = track.force + gain @ (z - track.force)
        covariance = (np.eye(3) - gain) @ prior
        track.covariance = 0.5 * (covariance + covariance.T)
        return gain


def _misfit(estimate: ContactEstimate) -> float:
    """The factor on an estimate's covariance: its chi-square per degree of freedom, >= 1."""
    if estimate.dof <= 0:
        return 1.0
    ratio = float(estimate.residual) / estimate.dof
    return max(1.0, ratio) if not np.isnan(ratio) else np.inf


def _merged(a: _Measurement, b: _Measurement) -> _Measurement:
    """Two contacts of one frame closer than the gate: one load, the forces summed."""
    weight_a = float(np.linalg.norm(a.force))
    weight_b = float(np.linalg.norm(b.force))
    share = 0.5 if weight_a + weight_b == 0 else weight_b / (weight_a + weight_b)
    return _Measurement(
        (1.0 - share) * a.arc_length + share * b.arc_length,
        max(a.arc_variance, b.arc_variance),
        (1.0 - share) * a.position + share * b.position,
        a.force + b.force,
        a.covariance + b.covariance,
        a.surface if share <= 0.5 else b.surface,
    )
