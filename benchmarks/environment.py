"""Contact simulation: references, convergence with the number of links, speed, residuals.

References the simulator does not share code with: (a) linear beam theory, the tip held on a
frictionless rigid plane by a tendon moment, force 3 EI d / L^3; (b) a large-deflection elastica
shooting written here (scipy's ODE integrator and root finder); (c) a linear spring wall, force
k times the penetration; (d) Coulomb friction on the wall, stick below mu and slip above with
hysteresis. Then the wall force at 25, 50 and 100 links, and the time per step over streams of
warm-started steps (the scenarios of :mod:`models.scenarios`) by number of active contacts, plus
cold solves, as the processor time of the solving thread (so that other processes on a shared
machine do not count; ``--repeat`` pools several runs of each stream), and again with the
scenarios stepped at 500 Hz, 2 ms of simulated time per step, the rate of a closed loop
(``--skip-500hz`` leaves that out); every converged state's complementarity and cone residuals.
Run on one core::

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/environment.py
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.optimize import fsolve  # noqa: E402

from models import (  # noqa: E402
    ContactSimulator,
    Environment,
    ParameterError,
    Plane,
    PointLoad,
    Tissue,
    presets,
    scenarios,
)

CATHETER = presets.yaftian()
L = CATHETER.length
EI = CATHETER.sections[0].bending_stiffness
R = 0.5 * CATHETER.outer_diameter
ARM = CATHETER.tendons[0].offset


class Residuals:
    """Largest complementarity [m] and cone [N] residuals over every state seen."""

    def __init__(self) -> None:
        self.complementarity = 0.0
        self.cone = 0.0
        self.states = 0

    def add(self, state) -> None:  # noqa: ANN001
        """Take the residuals of one converged state."""
        self.complementarity = max(self.complementarity, state.complementarity)
        self.cone = max(self.cone, state.cone)
        self.states += 1


def side_wall(x_wall: float, **contact) -> Plane:  # noqa: ANN003
    """The plane x = x_wall + R facing -x: the centreline touches it at x = x_wall."""
    return Plane([x_wall + R, 0.0, 0.0], [-1.0, 0.0, 0.0], **contact)


def tension_for_free_tip(deflection: float) -> float:
    """Tension whose end moment deflects the free tip by ``deflection`` (small angles) [N]."""
    return 2.0 * EI * deflection / L**2 / ARM


def elastica_tip_force(moment: float, x_tip: float) -> tuple[float, np.ndarray]:
    """Force on the tip of a clamped planar elastica bent by an end moment, holding it at x_tip.

    theta(s) from the z axis toward x; internal moment M - F (z_tip - z(s)); the force F acts
    along -x. Returns F [N] and the shape (x, z) at 201 arc lengths [m].
    """

    def shoot(force: float, z_tip: float):  # noqa: ANN202
        def rhs(_s: float, y: np.ndarray) -> list[float]:
            theta, _, z = y
            return [(moment - force * (z_tip - z)) / EI, np.sin(theta), np.cos(theta)]

        return solve_ivp(rhs, (0.0, L), [0.0, 0.0, 0.0], rtol=1e-12, atol=1e-14, dense_output=True)

    def mismatch(unknowns: np.ndarray) -> list[float]:
        end = shoot(*unknowns).y[:, -1]
        return [end[1] - x_tip, end[2] - unknowns[1]]

    free = moment * L**2 / (2 * EI)
    force, z_tip = fsolve(mismatch, [3 * EI * max(free - x_tip, 0.0) / L**3, L], xtol=1e-13)
    return float(force), shoot(force, z_tip).sol(np.linspace(0.0, L, 201))[1:].T


def references(residuals: Residuals) -> None:
    print("References (Yaftian's catheter, 50 links, wall facing -x at the tip's side)")
    header = f"{'case':<52} | {'simulated':>12} | {'reference':>12} | {'error':>9}"
    print(header)
    print("-" * len(header))

    def row(case: str, simulated: float, reference: float, unit: str) -> None:
        error = (simulated - reference) / reference
        print(f"{case:<52} | {simulated:10.6f} {unit} | {reference:10.6f} {unit} | {error:8.3%}")

    # (a) Free tip deflection 0.5 mm, the wall holds it at 0.25 mm.
    sim = ContactSimulator(CATHETER, Environment([side_wall(2.5e-4)]), 50)
    state = sim.solve([tension_for_free_tip(5e-4), 0.0])
    residuals.add(state)
    row("(a) small deflection: force vs 3 EI d / L^3", -state.total_contact_force[0],
        3 * EI * 2.5e-4 / L**3, "N")  # fmt: skip
    # (b) Free tip deflection ~11 mm (about 30 degrees), the wall at 6 mm.
    moment = 2 * EI * 12e-3 / L**2
    force, shape = elastica_tip_force(moment, 6e-3)
    sim = ContactSimulator(CATHETER, Environment([side_wall(6e-3)]), 50)
    state = sim.solve([moment / ARM, 0.0])
    residuals.add(state)
    row("(b) large deflection: force vs elastica", -state.total_contact_force[0], force, "N")
    positions = state.equilibrium.positions(np.linspace(0.0, L, 201))[:, [0, 2]]
    shape_error = np.max(np.linalg.norm(positions - shape, axis=1)) / L
    print(f"{'(b) large deflection: shape, max |p - p_ref| / L':<52} | {shape_error:>25.4%} |")
    # (c) Spring walls: series springs (k = 3000 N/m) and force = k * penetration (300 N/m).
    for k in (3000.0, 300.0):
        wall = side_wall(2.5e-4, tissue=Tissue.linear(k))
        state = ContactSimulator(CATHETER, Environment([wall]), 50).solve(
            [tension_for_free_tip(5e-4), 0.0]
        )
        residuals.add(state)
        simulated = sum(float(np.linalg.norm(c.force)) for c in state.contacts)
        spring = sum(k * c.penetration for c in state.contacts)
        row(f"(c) k = {k:g} N/m: force vs k * penetration ({len(state.contacts)} pts)",
            simulated, spring, "N")  # fmt: skip
        if k == 3000.0:
            beam = 3 * EI / L**3
            row("(c) k = 3000 N/m: force vs series springs", simulated,
                2.5e-4 * beam * k / (beam + k), "N")  # fmt: skip
    friction(residuals)


def friction(residuals: Residuals) -> None:
    """(d) Pressed on a wall with mu = 0.3, then loaded along it: stick, slip, hysteresis."""
    mu = 0.3
    sim = ContactSimulator(CATHETER, Environment([side_wall(1e-3, friction_coefficient=mu)]), 50)
    pressed = sim.solve([tension_for_free_tip(2e-3), 0.0])
    residuals.add(pressed)
    normal = -pressed.contacts[0].force[0]
    print(f"\n(d) friction, mu = {mu}: tip pressed with N = {normal:.5f} N, then a load along the")
    print("    wall (z: mu N, y: the ratio below times mu N); stick below mu, slip above")
    header = (
        f"{'load y / (mu N)':>15} | {'friction / (mu N)':>17} | {'sliding':>7} | "
        f"{'tip y moved [um]':>16}"
    )
    print(header)
    print("-" * len(header))
    previous = pressed.equilibrium.tip_position
    for ratio in (0.0, 0.5, 0.9, 1.3, 0.5, 0.0):
        load = PointLoad(L, [0.0, ratio * mu * normal, mu * normal])
        state = sim.solve([tension_for_free_tip(2e-3), 0.0], loads=[load])
        residuals.add(state)
        (contact,) = state.contacts
        share = np.hypot(contact.force[1], contact.force[2]) / (mu * -contact.force[0])
        tip = state.equilibrium.tip_position
        moved = 1e6 * (tip[1] - previous[1])
        print(f"{ratio:15.2f} | {share:17.6f} | {contact.sliding!s:>7} | {moved:16.3f}")
        previous = tip
    total = 1e6 * (previous[1] - pressed.equilibrium.tip_position[1])
    print(f"    unloaded, the tip stays {total:.3f} um from where it was pressed (hysteresis)")


def convergence(residuals: Residuals) -> None:
    print("\nConvergence with the number of links: contact force [N] (error against 200 links)")
    cases = {
        "(b) wall at 6 mm, large deflection": lambda n: ContactSimulator(
            CATHETER, Environment([side_wall(6e-3)]), n
        ).solve([2 * EI * 12e-3 / L**2 / ARM, 0.0]),
        "press_wall at 1.5 N (tilted, mu = 0.2)": lambda n: list(
            scenarios.press_wall(steps=6, n_links=n).run()
        )[-1][1],
    }
    counts = (25, 50, 100, 200)
    header = f"{'case':<40} | " + " | ".join(f"{n:>18} links" for n in counts)
    print(header)
    print("-" * len(header))
    for name, solve in cases.items():
        forces = []
        for n in counts:
            state = solve(n)
            residuals.add(state)
            forces.append(float(np.linalg.norm(state.total_contact_force)))
        cells = [f"{f:10.6f} ({(f - forces[-1]) / forces[-1]:+7.3%})" for f in forces]
        print(f"{name:<40} | " + " | ".join(f"{c:>24}" for c in cells))


def timed_solve(simulator: ContactSimulator, inputs: scenarios.ScenarioInputs) -> tuple:
    """One call, its processor time (this thread's) and its wall time [s]."""
    wall, cpu = time.perf_counter(), time.thread_time()
    state = simulator.solve(inputs.tensions, inputs.insertion, inputs.roll)
    return state, time.thread_time() - cpu, time.perf_counter() - wall


#: The benchmark's streams: the scenarios' default steps (20 ms of the moving wall, about 0.1 s
#: of the others: one step moves the inputs much more than a 500 Hz loop's).
STREAMS = {
    "press_wall (61 steps)": lambda: scenarios.press_wall(steps=61),
    "moving_wall (2 periods, 20 ms)": lambda: scenarios.moving_wall(periods=2.0),
    "vessel_insertion (48 steps)": lambda: scenarios.vessel_insertion(steps=48),
    "atrium (41 steps)": lambda: scenarios.atrium(),
}
#: The same scenarios stepped at 500 Hz (2 ms of simulated time per step), as a closed loop at
#: that rate steps its plant: the tension ramp over 3 s, one period of the wall, the insertion
#: at 10 mm/s over 46 mm, the atrium over 4 s.
STREAMS_500HZ = {
    "press_wall (1501 steps, 2 ms)": lambda: scenarios.press_wall(steps=1501),
    "moving_wall (1 period, 2 ms)": lambda: scenarios.moving_wall(
        periods=1.0, steps_per_period=500
    ),
    "vessel_insertion (2301 steps, 2 ms)": lambda: scenarios.vessel_insertion(steps=2301),
    "atrium (2001 steps, 2 ms)": lambda: scenarios.atrium(steps=2001),
}


def streams(residuals: Residuals, repeat: int, runs: dict, cold_solves: bool = True) -> None:
    """Time every warm-started call of the streams ``runs`` (and sampled cold solves)."""
    by_contacts: dict[int, list[float]] = {}
    per_stream = []
    cold: list[float] = []
    walls: list[float] = []
    refused = [0]  # cold starts refused: the straight catheter inside an obstacle
    for name, build in runs.items():
        times = []
        for _ in range(repeat):
            scenario = build()
            simulator = scenario.simulator()
            # scenario.run's loop, with each call timed.
            for time_ in scenario.times:
                scenario.move_obstacles(float(time_))
                state, cpu, wall = timed_solve(simulator, scenario.inputs(float(time_)))
                residuals.add(state)
                times.append(cpu)
                walls.append(wall)
                by_contacts.setdefault(min(len(state.contacts), 4), []).append(cpu)
        per_stream.append((name, times))
        if not cold_solves:
            continue
        # Cold: the same inputs, each solved from the straight shape with no memory, where the
        # straight catheter is clear of the obstacles (a start inside one is refused).
        scenario = build()
        simulator = scenario.simulator()
        for time_ in scenario.times[:: max(1, len(scenario.times) // 10)]:
            simulator.reset()
            scenario.move_obstacles(float(time_))
            try:
                state, cpu, _ = timed_solve(simulator, scenario.inputs(float(time_)))
            except ParameterError:
                refused[0] += 1
                continue
            cold.append(cpu)
            residuals.add(state)

    def stats(times: list[float]) -> str:
        t = 1e3 * np.array(times)
        return (
            f"{len(t):6d} | {np.median(t):8.2f} | {np.percentile(t, 90):8.2f} | "
            f"{np.percentile(t, 99):8.2f} | {t.max():8.2f}"
        )

    header = f"{'':<36} | {'steps':>6} | {'median':>8} | {'p90':>8} | {'p99':>8} | {'max':>8}  [ms]"
    print(header)
    print("-" * len(header))
    for name, times in per_stream:
        print(f"{name:<36} | {stats(times)}")
    for n in sorted(by_contacts):
        label = f"{n} active contact(s)" if n < 4 else "> 3 active contacts"
        print(f"{'all streams, ' + label:<36} | {stats(by_contacts[n])}")
    up_to_three = [t for n, times in by_contacts.items() if n <= 3 for t in times]
    print(f"{'all streams, <= 3 active contacts':<36} | {stats(up_to_three)}")
    if cold_solves:
        print(f"{'cold solves (every stream, sampled)':<36} | {stats(cold)}")
    print(f"{'wall time, every warm step':<36} | {stats(walls)}")
    if cold_solves:
        print(
            f"    ({refused[0]} sampled cold starts refused: the straight catheter inside an "
            "obstacle)"
        )


def main(argv: list[str] | None = None) -> int:
    """Run every part and print its table; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1, help="repetitions of each stream")
    parser.add_argument(
        "--skip-500hz", action="store_true", help="skip the 500 Hz streams (about a minute)"
    )
    args = parser.parse_args(argv)
    start = time.perf_counter()
    residuals = Residuals()
    references(residuals)
    convergence(residuals)
    print("\nSpeed at 50 links, one core: warm-started steps over the scenario streams")
    print("(processor time of the solving thread per call [ms]; wall time in the last line)")
    streams(residuals, max(1, args.repeat), STREAMS)
    if not args.skip_500hz:
        print("\nThe same at 500 Hz: 2 ms of simulated time per step (a closed loop's rate)")
        streams(residuals, 1, STREAMS_500HZ, cold_solves=False)
    print(
        f"\nResiduals over all {residuals.states} converged states: complementarity "
        f"{residuals.complementarity:.2e} m, cone {residuals.cone:.2e} N (tolerance 1e-9)"
    )
    print(f"total {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
