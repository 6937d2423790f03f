"""Long catheters in bounded memory, models too large refused before allocating, threads."""

from __future__ import annotations

import json
import subprocess
import sys
import threading

import numpy as np
import pytest

from models import Configuration, ModelTooLargeError, PointLoad, StaticsSolver, presets

_PEAK_SCRIPT = """
import json, resource
from models import PointLoad, presets
catheter = presets.yaftian()
chain = catheter.discretize({n_links})
eq = chain.solve_statics([1.0, 0.0], [PointLoad(catheter.length, force=[0.2, 0.0, -0.1])])
sensitivity = eq.force_sensitivity([catheter.length])
print(json.dumps({{"peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "tip": eq.tip_position.tolist(), "nv": chain.nv,
                  "sensitivity_norm": float(abs(sensitivity).max())}}))
"""


def _run(n_links: int) -> dict:
    result = subprocess.run(
        [sys.executable, "-c", _PEAK_SCRIPT.format(n_links=n_links)],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    return json.loads(result.stdout)


def test_400_links_solve_in_bounded_memory():
    # The bound: 1 GB at 400 links (1,200 coordinates). A dense pinocchio.Data alone
    # would take about 4 GB there.
    coarse, fine = _run(100), _run(400)
    assert fine["nv"] == 1200
    assert fine["peak_mb"] < 1024, fine
    # The same physics: the tip converges with second order in the link length, so 100 and
    # 400 links agree to well below 0.1 % of the 40 mm length.
    assert np.linalg.norm(np.subtract(fine["tip"], coarse["tip"])) < 4e-5
    assert np.isfinite(fine["sensitivity_norm"]) and fine["sensitivity_norm"] > 0


def test_models_too_large_are_refused_before_allocating():
    catheter = presets.yaftian()
    with pytest.raises(ModelTooLargeError, match="links"):
        catheter.discretize(10**10)  # would need terabytes: refused from the estimate alone
    chain = catheter.discretize(400)
    with pytest.raises(ModelTooLargeError, match="pinocchio.Data"):
        chain.scratch_data()  # its nv^3 buffers: about 110 GB at 1,200 coordinates
    deep = catheter.discretize(1500)
    with pytest.raises(ModelTooLargeError, match="URDF parser"):
        _ = deep.model  # Pinocchio's parser would overflow its stack
    with pytest.raises(ModelTooLargeError, match="dense"):
        catheter.discretize(50_000).check_dense(1, "the dense tangent")  # 180 GB


def test_one_chain_shared_by_threads_gives_the_serial_answers():
    catheter = presets.yaftian()
    chain = catheter.discretize(30)
    forces = np.linspace(0.02, 0.3, 12)
    arc_lengths = np.linspace(0.005, catheter.length, 7)

    def run(sign: float) -> list[np.ndarray]:
        solver = StaticsSolver(chain)  # one solver per thread; the chain is shared
        out = []
        for force in forces:
            eq = solver.solve([force, 0.0], [PointLoad(catheter.length, [sign * force, 0, 0])])
            out.append(np.concatenate([eq.positions(arc_lengths).ravel(), eq.q]))
            out.append(Configuration(chain, 0.5 * eq.q).curvatures(arc_lengths).ravel())
        return out

    serial = {sign: run(sign) for sign in (1.0, -1.0)}
    results: dict[float, list[np.ndarray]] = {}
    errors: list[BaseException] = []

    def worker(sign: float) -> None:
        try:
            for _ in range(3):
                results[sign] = run(sign)
                for got, expected in zip(results[sign], serial[sign], strict=True):
                    np.testing.assert_array_equal(got, expected)
        except BaseException as error:  # noqa: BLE001 - reported to the main thread
            errors.append(error)

    threads = [threading.Thread(target=worker, args=(sign,)) for sign in (1.0, -1.0)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not errors, errors
