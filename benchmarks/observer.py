"""Accuracy and speed of the contact observer on data it did not make.

Data: the independent Cosserat-rod shooting of ``tests/references.py`` (a continuous rod, not
the observer's PRB chain) read through simulated sensors (``tests/scenarios.py``): positions
0.1 mm at 32 points, FBG curvature 0.05 1/m at 32 gratings, tip pose 0.1 mm / 0.5 deg, tensions
1 % relative. Lateral = perpendicular to the true backbone tangent; errors are vector norms,
RMS over contacts and frames. NEES = normalized squared force error per degree of freedom.
"lat sd" = the lateral standard deviation the estimate claims (RMS of its covariance across
the tangent): where it exceeds the goal, the data cannot do better, or (at a tip on the
body's hypothesis, ``tip_cap="auto"``) the data cannot exclude a push back along the tangent
that would move the lateral estimate that much (``docs/covariance.md``). The observer runs with
its defaults (axial prior on, carried from frame to frame by ``axial_memory``); rows marked
"no temporal prior" fit each frame on its own, rows marked "no axial prior" show plain
constrained least squares, and the noise-free rows show the estimator exact without the prior
and the prior's pull with it.

The tip's cap (a contact at the distal end) is pushed into walls of random orientation in
the rows "tip into random walls" (``tests/cap_scenarios.py``): there the target is the
Cramer-Rao bound of the same error (:func:`observer.cramer_rao_bound`, RMS over frames: the
Fisher information of the observer's linearized measurement model at the true state, with
the tension noise), printed in the target column. Tensions are given to the observer with the
noise the data have (1 % of the reading).

Streaming speed is measured with the default reuse of linearizations and with full fits of
every frame ("reused%": frames fitted on a reused linearization; "iter": Gauss-Newton
linearizations per frame), on long smooth sequences (the accuracy frames jump far between
frames, and the contact count changes every frame in the multi-contact scenario): their data
come from a 64-link PRB chain, finer than the observer's, with the same noise.

Run: ``python benchmarks/observer.py [--frames N]`` (data generation dominates the run time).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import qpsolvers  # noqa: E402

from models import Configuration, PointLoad, presets  # noqa: E402
from models.kinematics import chain_kinematics  # noqa: E402
from observer import ContactObserver, ShapeMeasurement, Surface, cramer_rao_bound  # noqa: E402
from tests import cap_scenarios, scenarios  # noqa: E402


def tension_noise(tensions: np.ndarray) -> np.ndarray:
    """The tension sensors' noise as the data have it [N]: 1 % of the reading.

    (The observer's default, 1 % plus 1 mN, is meant for sensors of unknown quality: at the
    0-0.5 N of these scenarios it claims up to twice the noise the data have, and the
    covariance would claim that much more too.) The floor, 0.1 mN, keeps the tension prior of
    a slack tendon finite.
    """
    return np.maximum(scenarios.TENSION_RELATIVE_STD * np.asarray(tensions), 1e-4)


def nees_per_dof(error: np.ndarray, covariance: np.ndarray) -> float:
    """Normalized squared error per degree of freedom of the covariance [-].

    A covariance may claim a direction exactly (a force on a frictionless known surface lies
    along its normal: rank one): the error is normalized in the covariance's range and
    divided by its rank; an error beyond 1 uN outside the range breaks the claim (inf).
    """
    if not np.all(np.isfinite(covariance)):
        return float("nan")
    values, vectors = np.linalg.eigh(covariance)
    kept = values > 1e-12  # [N^2] (1 uN)^2: below any sensor's resolution
    along = vectors.T @ error
    if np.linalg.norm(along[~kept]) > 1e-6:  # [N]
        return float("inf")
    return float(np.sum(along[kept] ** 2 / values[kept]) / max(int(np.sum(kept)), 1))


def score(observer, frames, known_tip=False):  # noqa: ANN001, ANN201
    """Run the observer over a frame sequence; return the error statistics.

    ``observer`` may also be a list, one observer per frame (walls that change every frame).
    ``bound_mN`` / ``lateral_bound_mN``: the RMS over frames of the Cramer-Rao bound of the
    total and lateral force errors (:func:`observer.cramer_rao_bound`, at the true state,
    locations known, the axial part a nuisance parameter for the lateral one).
    """
    lateral, total, nees, location, right, times, statuses = [], [], [], [], 0, [], []
    predicted = []  # lateral variance the estimate claims [N^2]
    bound, lateral_bound = [], []  # Cramer-Rao bounds of the squared errors [N^2]
    observers = observer if isinstance(observer, list) else [observer] * len(frames)
    for observer, frame in zip(observers, frames, strict=True):
        if frame.contacts and observer.fixed_locations:
            crb = cramer_rao_bound(observer, frame.true_tensions, frame.shape, frame.contacts)
            for block, tangent in zip(crb, frame.tangents, strict=True):
                across = np.eye(3) - np.outer(tangent, tangent)
                bound.append(float(np.trace(block)))
                lateral_bound.append(float(np.trace(across @ block @ across)))
        start = time.perf_counter()
        estimate = observer.estimate(frame.tensions, frame.shape, tension_noise(frame.tensions))
        times.append(time.perf_counter() - start)
        statuses.append(estimate.status.value)
        right += len(estimate.contacts) == len(frame.contacts)
        for (s, force), tangent in zip(frame.contacts, frame.tangents, strict=True):
            if estimate.contacts:
                nearest = min(estimate.contacts, key=lambda c: abs(c.arc_length - s))
                error = nearest.force - force
                location.append(abs(nearest.arc_length - s))
                across = np.eye(3) - np.outer(tangent, tangent)
                predicted.append(float(np.trace(across @ nearest.force_covariance @ across)))
                nees.append(nees_per_dof(error, nearest.force_covariance))
            else:
                error = -force
                location.append(np.nan)
            lateral.append(np.linalg.norm(scenarios.lateral(error, tangent)))
            total.append(np.linalg.norm(error))
    rms = lambda x: float(np.sqrt(np.mean(np.square(x)))) if x else float("nan")  # noqa: E731
    return {
        "lateral_mN": 1e3 * rms(lateral),
        "claimed_mN": 1e3 * float(np.sqrt(np.mean(predicted))) if predicted else float("nan"),
        "total_mN": 1e3 * rms(total),
        "nees": float(np.mean(nees)) if nees else float("nan"),
        "location_mm": 1e3 * float(np.nanmedian(location)) if location else float("nan"),
        "count_right": right / len(frames),
        "ms": 1e3 * float(np.median(times)),
        "ok": sum(s in ("ok", "no_contact") for s in statuses) / len(frames),
        "not_ok": sorted(s for s in set(statuses) if s not in ("ok", "no_contact")),
        "bound_mN": 1e3 * float(np.sqrt(np.mean(bound))) if bound else float("nan"),
        "lateral_bound_mN": 1e3 * float(np.sqrt(np.mean(lateral_bound)))
        if lateral_bound
        else float("nan"),
    }


def row(name: str, target: str, result: dict) -> None:
    print(
        f"{name:<44} {result['lateral_mN']:8.2f} {result['claimed_mN']:8.2f} "
        f"{result['total_mN']:8.2f} {result['nees']:6.2f} "
        f"{result['location_mm']:7.2f} {100 * result['count_right']:6.0f} {result['ms']:8.2f}"
        f" {100 * result['ok']:5.0f}  {target}"
        + (f"  (not ok: {', '.join(result['not_ok'])})" if result["not_ok"] else "")
    )


def accuracy(n_frames: int) -> None:
    rng = np.random.default_rng(2026)
    print("Accuracy on Cosserat-rod data (observer: 50-link PRB)")
    print(
        f"{'scenario':<44} {'lat[mN]':>8} {'lat sd':>8} {'tot[mN]':>8} {'NEES':>6} {'loc[mm]':>7} "
        f"{'n ok%':>6} {'ms':>8} {'st ok%':>5}  target"
    )
    yaftian = presets.yaftian()
    tip = [yaftian.length]
    # From positions the result swings with the noise draw (3.3-4.9 mN over draws of 10-20
    # frames): pool four draws.
    frames = [f for _ in range(4) for f in scenarios.yaftian_tip_frames(n_frames, rng)]
    obs = ContactObserver(yaftian, max_contacts=1, contact_locations=tip)
    row(f"Yaftian tip, 32 positions ({len(frames)} frames)", "lateral <= 3 mN", score(obs, frames))
    obs = ContactObserver(yaftian, max_contacts=1, contact_locations=tip, refinement="nlp")
    row("  same, exact-cone NLP refinement", "lateral <= 3 mN", score(obs, frames))
    obs = ContactObserver(yaftian, max_contacts=1, contact_locations=tip, axial_memory=0)
    row("  same, no temporal prior (axial_memory=0)", "lateral <= 3 mN", score(obs, frames))
    obs = ContactObserver(yaftian, max_contacts=1, contact_locations=tip, axial_prior=False)
    row("  same, no axial prior", "lateral <= 3 mN", score(obs, frames))
    # The default (tip_cap="auto") does not know that the side of the tip touches: where
    # the data do not see the axial part, the covariance claims what they leave open (a
    # push back along the tangent, which leaks into the lateral estimate). Told so, the
    # body's cone bounds it.
    obs = ContactObserver(yaftian, max_contacts=1, contact_locations=tip, tip_cap="body")
    row('  same, side touching (tip_cap="body")', "lateral <= 3 mN", score(obs, frames))
    # The true axial part (-0.14 of the lateral above) decides how far the prior pulls: from
    # positions alone the axial force is barely observed, and its error leaks into the lateral.
    # (Their own noise draws: the rows below keep theirs.)
    draws = np.random.default_rng(2027)
    for axial in (0.0, 0.14, -0.27):
        frames = [
            f for _ in range(4) for f in scenarios.yaftian_tip_frames(n_frames, draws, axial=axial)
        ]
        obs = ContactObserver(yaftian, max_contacts=1, contact_locations=tip)
        row(f"  same, axial part {axial:+.2f} of the lateral", "(physics)", score(obs, frames))
    # The temporal prior's worst case: a friction state that changes at random every frame.
    frames = [
        f
        for _ in range(4)
        for f in scenarios.yaftian_tip_frames(
            n_frames, draws, axial=draws.uniform(-0.28, 0.28, n_frames)
        )
    ]
    for memory in (10.0, 0.0):
        obs = ContactObserver(yaftian, max_contacts=1, contact_locations=tip, axial_memory=memory)
        row(
            f"  same, axial part random each frame, memory {memory:g}",
            "(physics)",
            score(obs, frames),
        )
    frames = scenarios.yaftian_tip_frames(n_frames, rng, positions=False, curvatures=True)
    obs = ContactObserver(yaftian, max_contacts=1, contact_locations=tip)
    row("Yaftian tip, 32 FBG curvatures", "lateral <= 1 mN", score(obs, frames))
    back = scenarios.frictionless(presets.back2016())
    frames = scenarios.back_tip_frames(n_frames, rng)
    obs = ContactObserver(back, max_contacts=1, contact_locations=[back.length])
    row("Back 4 tendons, 3D tip, 32 positions", "lateral <= 3 mN", score(obs, frames))
    obs = ContactObserver(back, max_contacts=1, contact_locations=[back.length], refinement="nlp")
    row("  same, exact-cone NLP refinement", "lateral <= 3 mN", score(obs, frames))
    frames = scenarios.back_wall_frames(n_frames, rng)
    wall = Surface(point=np.zeros(3), normal=scenarios.WALL_NORMAL, capture_distance=1.0)
    obs = ContactObserver(back, max_contacts=1, contact_locations=[back.length], surfaces=[wall])
    row("Back, wall normal given, 32 positions", "total <= 10 mN", score(obs, frames))
    frames = scenarios.back_wall_frames(n_frames, rng, positions=False, curvatures=True)
    obs = ContactObserver(back, max_contacts=1, contact_locations=[back.length], surfaces=[wall])
    row("  same, 32 FBG curvatures", "total <= 10 mN", score(obs, frames))
    frames = scenarios.back_tip_frames(n_frames, rng, positions=False, tip_pose=True)
    obs = ContactObserver(back, max_contacts=1, contact_locations=[back.length])
    row("Back, tip pose only (0.1 mm, 0.5 deg)", "lateral <= 10 mN", score(obs, frames))
    cap_walls(n_frames, np.random.default_rng(2028))  # its own draws: rows added above keep them
    # Two draws: the NEES of a dozen frames scatters by about +-0.2.
    frames = [
        f for _ in range(2) for f in scenarios.multi_contact_frames(n_frames, rng, curvatures=True)
    ]
    obs = ContactObserver(scenarios.long_catheter(), max_contacts=3)
    row(
        f"1-3 unknown contacts, FBG + pos. ({len(frames)} fr.)",
        "loc<=1mm lat<=10mN n>=95%",
        score(obs, frames),
    )
    free_space(max(n_frames, 200), rng)


def cap_walls(n_frames: int, rng: np.random.Generator) -> None:
    """The tip's cap pushed into walls of random orientation (mu = 0.5), Back's catheter.

    Each frame its own wall, from head-on to grazing, the force anywhere in the wall's
    friction cone (``tests/cap_scenarios.py``), so that the axial part often dominates; the
    observer is told mu = 0.5 and that the tip may be pushed any way (``tip_cap="open"``);
    "auto" rows show the default, whose body hypothesis at the tip claims too narrow an axial
    spread where the data do not see a head-on push. CRB: the Cramer-Rao bound of the same
    error (RMS over frames).
    """
    back = scenarios.frictionless(presets.back2016())
    tip = [back.length]
    mu = cap_scenarios.WALL_FRICTION
    fbg, normals, points = cap_scenarios.back_cap_frames(
        n_frames, rng, positions=False, curvatures=True
    )
    obs = ContactObserver(
        back, max_contacts=1, contact_locations=tip, friction_coefficient=mu, tip_cap="open"
    )
    result = score(obs, fbg)
    bound = result["bound_mN"]
    row(
        "Back, tip into random walls, 32 FBG",
        f"total <= 1.5 x CRB {bound:.2f} = {1.5 * bound:.2f} mN",
        result,
    )
    frames, _, _ = cap_scenarios.back_cap_frames(n_frames, rng)
    obs = ContactObserver(
        back, max_contacts=1, contact_locations=tip, friction_coefficient=mu, tip_cap="open"
    )
    result = score(obs, frames)
    bound = result["lateral_bound_mN"]
    row(
        "  same, 32 positions",
        f"lateral <= 1.5 x CRB {bound:.2f} = {1.5 * bound:.2f} mN",
        result,
    )
    walls = [
        ContactObserver(
            back,
            max_contacts=1,
            contact_locations=tip,
            surfaces=[Surface(point, normal, friction_coefficient=mu)],
            tip_cap="open",
        )
        for point, normal in zip(points, normals, strict=True)
    ]
    row("  same walls given as Surface, 32 FBG", "total <= 10 mN", score(walls, fbg))
    obs = ContactObserver(back, max_contacts=1, contact_locations=tip, friction_coefficient=mu)
    row('  32 FBG, tip_cap="auto" (default)', "(hypotheses)", score(obs, fbg))
    obs = ContactObserver(back, max_contacts=1, contact_locations=tip, friction_coefficient=mu)
    row('  32 positions, tip_cap="auto" (default)', "(hypotheses)", score(obs, frames))


def wall_press(n_frames: int, rng: np.random.Generator) -> None:
    """The tip pressed into a still wall with friction, sliding on it (force regulation).

    Yaftian's catheter bent by 0.6-1.2 N, the wall head-on (normal along -t) or oblique (60
    deg), normal force 0.05-0.3 N, the friction force at the cone's edge against the tip's
    sliding (``tests/cap_scenarios.py``). The wall is given as a ``Surface`` with its
    friction coefficient (as the force regulation gives it), or not ("unknown wall": the
    cap open with the wall's mu). "n err" is the error along the wall's normal (what force
    regulation needs), "tot" the 3D error, each beside its Cramer-Rao bound (RMS over
    frames; without the cone, which the bound leaves out: below the bound the cone's
    information shows). "NEES" over the frames with a contact, "NEES ok" over those
    reported ``ok`` (a frame reported otherwise says its numbers are not to be used).
    """
    print("\nTip pressed into a still wall with friction, sliding (Yaftian, Cosserat data)")
    print(
        f"{'scenario':<44} {'n err':>8} {'n CRB':>8} {'tot':>8} {'tot CRB':>8} {'NEES':>6} "
        f"{'NEES ok':>7} {'st ok%':>6}  [mN]"
    )
    yaftian = presets.yaftian()
    tip = [yaftian.length]
    cases = [(mu, tilt) for mu in (0.0, 0.2) for tilt in (0.0, 60.0)]
    for (mu, tilt), sensors in [
        (case, sensors) for case in cases for sensors in ("32 positions", "32 FBG")
    ]:
        fbg = dict(positions=False, curvatures=True) if sensors == "32 FBG" else {}
        frames, normals = cap_scenarios.wall_press_frames(
            n_frames, rng, mu, np.deg2rad(tilt), **fbg
        )
        walls = [
            ContactObserver(
                yaftian,
                max_contacts=1,
                contact_locations=tip,
                surfaces=[Surface(np.zeros(3), n, friction_coefficient=mu, capture_distance=1.0)],
            )
            for n in normals
        ]
        name = f"mu {mu:.1f}, {'head-on' if tilt == 0 else f'{tilt:.0f} deg'}, {sensors}"
        _press_row(f"{name}, Surface", walls, frames, normals)
        if mu > 0 and tilt > 0:
            unknown = ContactObserver(
                yaftian,
                max_contacts=1,
                contact_locations=tip,
                friction_coefficient=mu,
                tip_cap="open",
            )
            _press_row(f"{name}, unknown wall", [unknown] * n_frames, frames, normals)


def _press_row(name: str, observers: list, frames: list, normals: list) -> None:
    normal, total, nees, bound_n, bound, ok = [], [], [], [], [], 0
    nees_ok, others = [], set()  # the NEES of the frames reported ok; the other statuses
    for observer, frame, n in zip(observers, frames, normals, strict=True):
        crb = cramer_rao_bound(observer, frame.true_tensions, frame.shape, frame.contacts)[0]
        bound_n.append(float(n @ crb @ n))
        bound.append(float(np.trace(crb)))
        estimate = observer.estimate(frame.tensions, frame.shape, tension_noise(frame.tensions))
        ok += estimate.status.value == "ok"
        if estimate.status.value != "ok":
            others.add(estimate.status.value)
        true = frame.contacts[0][1]
        found = estimate.contacts[0] if estimate.contacts else None
        error = (found.force if found else np.zeros(3)) - true
        normal.append(float(error @ n))
        total.append(float(np.linalg.norm(error)))
        if found is not None:
            nees.append(nees_per_dof(error, found.force_covariance))
            if estimate.status.value == "ok":
                nees_ok.append(nees[-1])
    rms = lambda x: 1e3 * float(np.sqrt(np.mean(np.square(x))))  # noqa: E731
    print(
        f"{name:<44} {rms(normal):8.1f} {1e3 * np.sqrt(np.mean(bound_n)):8.1f} "
        f"{rms(total):8.1f} {1e3 * np.sqrt(np.mean(bound)):8.1f} {np.mean(nees):6.2f} "
        f"{np.mean(nees_ok) if nees_ok else np.nan:7.2f} {100 * ok / len(frames):6.0f}"
        + (f"  (not ok: {', '.join(sorted(others))})" if others else "")
    )


def free_space(n_frames: int, rng: np.random.Generator) -> None:
    """False contacts in free space (0.5 % of 200 frames is one frame)."""
    catheter = scenarios.long_catheter()
    obs = ContactObserver(catheter, max_contacts=3)
    alarms = 0
    for i in range(n_frames):
        tensions = [0.1 + 0.8 * (0.5 - 0.5 * np.cos(2 * np.pi * i / n_frames)), 0.0]
        frame = scenarios.simulate(catheter, tensions, [], rng, curvatures=True)
        estimate = obs.estimate(frame.tensions, frame.shape, tension_noise(frame.tensions))
        alarms += any(np.linalg.norm(c.force) > 0.01 for c in estimate.contacts)
    print(
        f"free space, varying tension: contact > 10 mN in {100 * alarms / n_frames:.1f} % of "
        f"{n_frames} frames (target <= 0.5 %)"
    )


def exactness() -> None:
    catheter = scenarios.long_catheter()
    contacts = [(0.0531, np.array([0.0, -0.1, 0.0])), (0.0923, np.array([0.06, 0.04, 0.0]))]
    eq = catheter.discretize(50).solve_statics([0.5, 0.0], [PointLoad(s, f) for s, f in contacts])
    s = np.linspace(catheter.length / 32, catheter.length, 32)
    s_fbg = np.linspace(catheter.length / 64, catheter.length - catheter.length / 64, 32)
    shape = ShapeMeasurement(
        arc_lengths=s,
        positions=eq.positions(s),
        position_std=1e-4,
        curvature_arc_lengths=s_fbg,
        curvatures=eq.curvatures(s_fbg)[:, :2],
        curvature_std=0.05,
    )
    print("\nNoise-free data from the observer's own discretization (2 unknown contacts)")
    solvers = [
        x for x in ("daqp", "quadprog", "proxqp", "osqp") if x in qpsolvers.available_solvers
    ]
    for solver, prior in [(x, False) for x in solvers] + [(solvers[0], True)]:
        est = ContactObserver(
            catheter, max_contacts=3, qp_solver=solver, axial_prior=prior
        ).estimate([0.5, 0.0], shape)
        force_error = max(
            np.linalg.norm(c.force - f) for c, (_, f) in zip(est.contacts, contacts, strict=False)
        )
        location_error = max(
            abs(c.arc_length - sc) for c, (sc, _) in zip(est.contacts, contacts, strict=False)
        )
        nees = max(
            float((c.force - f) @ np.linalg.solve(c.force_covariance, c.force - f))
            for c, (_, f) in zip(est.contacts, contacts, strict=False)
        )
        name = f"{solver}, axial prior" if prior else f"{solver}, no prior"
        print(
            f"  {name:<20} contacts {len(est.contacts)}  max force error {force_error:.1e} N  "
            f"max location error {location_error:.1e} m  max NEES {nees:.1e}  "
            f"({1e3 * est.solve_time:.0f} ms)"
        )


def streaming(n_frames: int = 200) -> None:
    """Median time per estimate over smooth streams (1 ms apart at a 0.5 N/s force rate)."""
    rng = np.random.default_rng(7)
    print(f"\nStreaming speed, {n_frames} smooth frames, 1 core (data: 64-link PRB + noise)")
    print(
        f"  {'stream':<46} {'median ms':>9} {'mean ms':>7} {'p90 ms':>7} {'per s':>6} "
        f"{'iter':>5} {'reused%':>6}  target (per s = 1 / median)"
    )
    yaftian = presets.yaftian()
    t = np.arange(n_frames) * 1e-3  # [s]
    tip_force = [[(yaftian.length, np.array([-0.2 - 0.5 * x, 0.0, -0.02]))] for x in t]
    tensions = [[0.6 + 0.2 * np.sin(2 * np.pi * x), 0.0] for x in t]
    frames = scenarios.prb_stream(yaftian, tensions, tip_force, rng)
    for tolerance in (0.1, 0.0):
        obs = ContactObserver(
            yaftian,
            max_contacts=1,
            contact_locations=[yaftian.length],
            linearization_tolerance=tolerance,
        )
        name = "Yaftian tip contact, 32 positions" + (", full fits" if tolerance == 0 else "")
        _time_stream(name, obs, frames, ">= 2000/s")
    # A long catheter's discretization: 200 links (600 DoF), the tangent factorized in O(n).
    obs = ContactObserver(yaftian, n_links=200, max_contacts=1, contact_locations=[yaftian.length])
    _time_stream("Yaftian tip contact, 32 positions, 200 links", obs, frames, ">= 500/s")
    catheter = scenarios.long_catheter()
    frames = scenarios.multi_contact_stream(n_frames, rng)
    for tolerance in (0.1, 0.0):
        obs = ContactObserver(catheter, max_contacts=3, linearization_tolerance=tolerance)
        name = "3 unknown contacts, FBG + positions" + (", full fits" if tolerance == 0 else "")
        _time_stream(name, obs, frames, ">= 1000/s")


def _time_stream(name, obs, frames, target) -> None:  # noqa: ANN001
    times, iterations, statuses, reused = [], [], set(), 0
    for i, (tensions, shape) in enumerate(frames):
        estimate = obs.estimate(tensions, shape)
        if i >= 5:  # the first frames find the contacts from scratch
            times.append(estimate.solve_time)
            iterations.append(estimate.iterations)
            reused += estimate.linearized
        statuses.add(estimate.status.value)
    ms = 1e3 * np.median(times)
    print(
        f"  {name:<46} {ms:9.2f} {1e3 * np.mean(times):7.2f} "
        f"{1e3 * np.percentile(times, 90):7.2f} {1e3 / ms:6.0f} {np.mean(iterations):5.1f} "
        f"{100 * reused / len(times):6.0f}  {target}  (statuses: {', '.join(sorted(statuses))})"
    )


def floor() -> None:
    """Time of the pieces that every frame needs: kinematics, tangent, one QP."""
    catheter = presets.yaftian()
    chain = catheter.discretize(50)
    q = chain.solve_statics([0.5, 0.0], [PointLoad(0.04, [-0.1, 0, 0])]).q
    import pinocchio as pin

    data = chain.scratch_data()
    n = 2000
    start = time.perf_counter()
    for _ in range(n):
        pin.computeJointJacobians(chain.model, data, q)
    kinematics = (time.perf_counter() - start) / n
    start = time.perf_counter()
    for _ in range(n):
        chain_kinematics(chain, q)
    own_kinematics = (time.perf_counter() - start) / n
    start = time.perf_counter()
    for _ in range(200):
        Configuration(chain, q).positions(np.linspace(0.001, 0.04, 32))
    shape = (time.perf_counter() - start) / 200
    rng = np.random.default_rng(0)
    A = rng.normal(size=(96, 7))
    P, g = A.T @ A, A.T @ rng.normal(size=96)
    G = rng.normal(size=(2, 7))
    h = np.ones(2)
    print("\nPer-frame floor (50 links, 1 core, median)")
    print(f"  Pinocchio computeJointJacobians: {1e6 * kinematics:7.1f} us")
    print(
        f"  models.kinematics.chain_kinematics (O(n) memory, what the library uses): "
        f"{1e6 * own_kinematics:7.1f} us"
    )
    print(f"  positions at 32 points (kinematics + link frames): {1e6 * shape:7.1f} us")
    for solver in [
        x for x in ("daqp", "quadprog", "proxqp", "osqp") if x in qpsolvers.available_solvers
    ]:
        times = []
        for _ in range(200):
            start = time.perf_counter()
            qpsolvers.solve_qp(P, g, G, h, solver=solver)
            times.append(time.perf_counter() - start)
        print(f"  QP, 7 variables, {solver:<9}: {1e6 * np.median(times):7.1f} us")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20)
    args = parser.parse_args()
    accuracy(args.frames)
    wall_press(max(args.frames // 2, 4), np.random.default_rng(2029))
    exactness()
    streaming()
    floor()


if __name__ == "__main__":
    main()
