"""Accuracy of the PRB statics against references that share no code with it.

Prints, for n = 10 ... 200 links, the tip error (in % of L) against

- the large-deflection elastica (dead tip force, alpha = P L^2 / EI from 0.5 to 20), with the
  tip angle of the elastica and of the chain at the finest discretization (a chain on another
  equilibrium branch shows as an error of order 100 % and a tip angle far from the elastica's),
- an independent 3D Cosserat-rod shooting (two sections, two tendons, a lateral load between
  joints, nonzero twist),

and the observed convergence order (``nan`` when one of the two finest solves failed or is on
another branch). A solve that raises ``ConvergenceError`` prints ``fail``.
The references live in ``tests/references.py``.

Usage::

    python benchmarks/statics_accuracy.py [--links 10 25 50 100 200]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from models import Catheter, ConvergenceError, PointLoad, Section, Tendon  # noqa: E402
from tests.references import cosserat_rod, elastica_shooting, elastica_tip  # noqa: E402

LINKS = (10, 25, 50, 100, 200)
#: Load indices of the elastica table; beyond about 10 a Newton solve from the straight shape
#: can reach another equilibrium branch, which is what the larger values check.
ALPHAS = (0.5, 1.0, 2.0, 5.0, 10.0, 12.0, 15.0, 20.0)


def tip_angle(eq) -> float:  # noqa: ANN001 - models.Equilibrium
    """Tip tangent angle from +z toward +x, unwrapped along the backbone [deg]."""
    s = np.linspace(0.0, eq.chain.catheter.length, 8 * eq.chain.n_links + 1)
    t = eq.tangents(s)
    return float(np.degrees(np.unwrap(np.arctan2(t[:, 0], t[:, 2]))[-1]))


#: A tip error above this fraction of L is another equilibrium branch, not discretization error.
WRONG_BRANCH = 0.1


def order_of(errors: list[float], links: tuple[int, ...]) -> float:
    """Observed order between the two finest discretizations (nan if one failed)."""
    last = np.array(errors[-2:])
    if len(links) < 2 or not np.all(np.isfinite(last)) or np.any(last > WRONG_BRANCH):
        return float("nan")
    return float(np.log(errors[-2] / errors[-1]) / np.log(links[-1] / links[-2]))


def elastica_table(links: tuple[int, ...]) -> None:
    length, ei = 0.04, 7.237e-4
    cat = Catheter(
        length=length,
        outer_diameter=3e-3,
        sections=[Section(length, ei, ei / 1.3)],
        tendons=[],
    )
    print("Tip error vs large-deflection elastica [% of L]; tip angle [deg]")
    print(
        f"{'alpha':>6} | "
        + " ".join(f"n={n:<5d}" for n in links)
        + f" | order | elastica | n={links[-1]}"
    )
    errors = {alpha: [] for alpha in ALPHAS}
    angles = {}
    for n in links:
        chain = cat.discretize(n)  # one chain per size: building it dominates at large n
        for alpha in ALPHAS:
            x, z = elastica_tip(alpha)
            try:
                eq = chain.solve_statics(
                    [], loads=[PointLoad(length, force=[alpha * ei / length**2, 0, 0])]
                )
            except ConvergenceError:
                errors[alpha].append(float("nan"))
                angles[alpha] = float("nan")
                continue
            errors[alpha].append(float(np.linalg.norm(eq.tip_position / length - [x, 0, z])))
            angles[alpha] = tip_angle(eq)
    for alpha in ALPHAS:
        cells = " ".join(
            f"{100 * e:7.4f}" if np.isfinite(e) else f"{'fail':>7}" for e in errors[alpha]
        )
        reference = np.degrees(elastica_shooting(alpha)["theta"][-1])
        print(
            f"{alpha:6.1f} | {cells} | {order_of(errors[alpha], links):5.2f} | "
            f"{reference:8.3f} | {angles[alpha]:8.3f}"
        )


def cosserat_table(links: tuple[int, ...]) -> None:
    ei_shaft, ei_tip = 2.0e-3, 7.0e-4
    cat = Catheter(
        length=0.06,
        outer_diameter=3e-3,
        sections=[Section(0.025, ei_shaft, ei_shaft / 1.3), Section(0.035, ei_tip, ei_tip / 1.3)],
        tendons=[Tendon(1.2e-3, 0.3), Tendon(1.2e-3, 2.2, anchor=0.045)],
    )
    tensions = [0.8, 0.5]
    load = PointLoad(0.0373, force=[-0.03, 0.05, 0.01], moment=[0.0, 0.0, 1e-3])
    s = np.linspace(0, cat.length, 25)
    reference = cosserat_rod(
        cat.length,
        [(c.length, c.bending_stiffness, c.torsional_stiffness) for c in cat.sections],
        tendons=[(t.offset, t.angle, t.anchor, T) for t, T in zip(cat.tendons, tensions)],
        loads=[(load.arc_length, load.force, load.moment)],
        eval_arc_lengths=s,
    )
    print("\n3D case vs Cosserat rod: max backbone position error [% of L]")
    print(" ".join(f"n={n:<5d}" for n in links))
    errors = []
    for n in links:
        eq = cat.discretize(n).solve_statics(tensions, loads=[load])
        errors.append(np.linalg.norm(eq.positions(s) - reference["positions"], axis=1).max())
    print(" ".join(f"{100 * e / cat.length:7.4f}" for e in errors))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--links", type=int, nargs="+", default=list(LINKS), help="chain sizes (links)"
    )
    links = tuple(sorted(parser.parse_args().links))
    elastica_table(links)
    cosserat_table(links)


if __name__ == "__main__":
    main()
