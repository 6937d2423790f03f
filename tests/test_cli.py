"""The ``catheter`` command line: each subcommand, the plot, and batches on processes and Dask."""

from __future__ import annotations

import numpy as np
import pytest

from models import scenarios
from models.recording import Recording, simulate_recording
from observer.batch import EstimateOptions, estimate_file, estimate_files
from observer.cli import main

SUBCOMMANDS = ["demo", "simulate", "estimate", "plot", "view", "calibrate", "urdf"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("runs")
    paths = []
    for seed in (0, 1):
        scenario = scenarios.press_wall(steps=5)
        paths.append(
            simulate_recording(folder / f"run{seed}.h5", scenario, rng=np.random.default_rng(seed))
        )
    return paths


@pytest.mark.parametrize("command", ["", *SUBCOMMANDS])
def test_every_subcommand_has_help(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"] if command else ["--help"])
    assert exit_.value.code == 0
    assert "usage: catheter" in capsys.readouterr().out


def test_estimate_writes_what_the_python_api_gives_and_prints_errors(runs, tmp_path, capsys):
    out = tmp_path / "out.h5"
    assert main(["estimate", str(runs[0]), "-o", str(out), "--max-contacts", "2"]) == 0
    printed = capsys.readouterr().out
    assert "run0.h5" in printed and "|df| RMS [N]" in printed
    reference = tmp_path / "reference.h5"
    estimate_file(runs[0], reference, EstimateOptions(max_contacts=2))
    with Recording(out) as a, Recording(reference) as b:
        for name in ["estimate/forces", "estimate/arc_lengths", "estimate/force_covariances"]:
            np.testing.assert_array_equal(a.read(name), b.read(name), err_msg=name)
        assert list(a.contact_track("estimate").status) == list(b.contact_track("estimate").status)
        assert a.attributes("estimate")["max_contacts"] == 2


def test_plot_writes_a_png_that_is_not_blank(runs, tmp_path):
    from matplotlib.image import imread

    out = tmp_path / "out.h5"
    estimate_file(runs[0], out)
    assert main(["plot", str(out), "-o", str(tmp_path / "forces.png")]) == 0
    pixels = imread(tmp_path / "forces.png")
    assert pixels.shape[0] > 200 and pixels.shape[1] > 200
    # A blank figure has one colour; curves, bands and text spread the values.
    assert pixels[..., :3].std() > 0.05


def test_plot_of_a_recording_without_estimates_is_a_clear_error(runs, tmp_path, capsys):
    assert main(["plot", str(runs[0]), "-o", str(tmp_path / "x.png")]) == 2
    assert "no estimate/ group" in capsys.readouterr().err


def test_estimate_of_a_bad_file_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5")
    assert main(["estimate", str(bad), "-o", str(tmp_path / "o.h5")]) == 2
    assert "not a readable HDF5 file" in capsys.readouterr().err


def test_simulate_and_urdf(tmp_path):
    assert main(["simulate", "press_wall", str(tmp_path / "s.h5"), "--steps", "3"]) == 0
    with Recording(tmp_path / "s.h5") as rec:
        assert rec.n_frames == 3 and rec.has_truth
    assert main(["urdf", "khan", str(tmp_path / "k.urdf"), "--links", "10"]) == 0
    assert main(["urdf", str(tmp_path / "missing.yaml"), str(tmp_path / "m.urdf")]) == 2
    text = (tmp_path / "k.urdf").read_text()
    assert text.count("<link") >= 10


def test_view_writes_the_replay(runs, tmp_path):
    pytest.importorskip("meshcat")
    out = tmp_path / "out.h5"
    estimate_file(runs[0], out, EstimateOptions(n_links=20))
    assert main(["view", str(out), "--html", str(tmp_path / "v.html")]) == 0
    assert (tmp_path / "v.html").stat().st_size > 10_000


def _results(folder, names):
    results = {}
    for name in names:
        with Recording(folder / name) as rec:
            results[name] = (rec.read("estimate/forces"), rec.read("estimate/arc_lengths"))
    return results


def test_batch_on_processes_and_on_dask_equals_the_serial_run(runs, tmp_path):
    distributed = pytest.importorskip("distributed")
    names = [p.name for p in runs]
    options = EstimateOptions(max_contacts=2, n_links=30)
    done = []
    estimate_files(runs, tmp_path / "serial", options, workers=1, progress=done.append)
    assert sum(done) == 10  # one combined count over both files' frames
    serial = _results(tmp_path / "serial", names)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        done.clear()
        estimate_files(
            runs,
            tmp_path / "dask",
            options,
            scheduler=cluster.scheduler_address,
            progress=done.append,
            timeout=120,
        )
    assert sum(done) == 10
    on_dask = _results(tmp_path / "dask", names)
    for name in names:
        for a, b in zip(serial[name], on_dask[name], strict=True):
            np.testing.assert_array_equal(a, b, err_msg=f"{name}: dask differs from serial")


def test_batch_in_local_processes_equals_the_serial_run(runs, tmp_path):
    names = [p.name for p in runs]
    options = EstimateOptions(max_contacts=2, n_links=30)
    estimate_files(runs, tmp_path / "serial", options, workers=1)
    estimate_files(runs, tmp_path / "processes", options, workers=2)
    serial, parallel = _results(tmp_path / "serial", names), _results(tmp_path / "processes", names)
    for name in names:
        for a, b in zip(serial[name], parallel[name], strict=True):
            np.testing.assert_array_equal(a, b, err_msg=f"{name}: processes differ from serial")
