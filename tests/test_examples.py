"""Smoke tests: the demo and every example run headless, in bounded time."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from observer.demo import main, statics_sweep

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


def test_demo_runs_and_writes_urdf(tmp_path, capsys):
    assert main(["--links", "20", "--output-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "tip load" in out and (tmp_path / "yaftian.urdf").is_file()
    assert "rigid wall" in out  # the contact simulation part


def test_demo_sweep_is_physical():
    rows = statics_sweep(n_links=20)
    free_x = [row["free_x"] for row in rows]
    assert free_x[0] == pytest.approx(0.0, abs=1e-9) and all(
        a < b for a, b in zip(free_x, free_x[1:])
    ), "pulling tendon 1 harder bends the tip further toward +x"
    assert all(row["load_x"] < row["free_x"] for row in rows), "the -x tip load pushes back"


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs_headless(script, tmp_path):
    result = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, f"{script.name} failed:\n{result.stdout}\n{result.stderr}"


INSTALL_COMMANDS = ('pip install "catheter-observer[viz]"', 'pip install ".[viz]"')


@pytest.mark.parametrize("flags", [["--html", "sweep.html"], ["--meshcat", "--hold", "0"]])
def test_example_without_viz_extra_prints_one_line(flags, tmp_path):
    # A child interpreter in which meshcat cannot be imported, as without the viz extra.
    script = ROOT / "examples" / "inspect_sweep.py"
    code = (
        "import runpy, sys\n"
        "sys.modules['meshcat'] = None\n"
        f"sys.argv = [{script.name!r}, '--steps', '2', '--links', '10', *{flags!r}]\n"
        f"runpy.run_path({str(script)!r}, run_name='__main__')\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 2, f"exit code {result.returncode}:\n{result.stderr}"
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and all(command in lines[0] for command in INSTALL_COMMANDS), lines
    assert not (tmp_path / "sweep.html").exists()


def test_example_main_returns_2_without_viz_extra(monkeypatch, capsys, tmp_path):
    import runpy

    monkeypatch.setitem(sys.modules, "meshcat", None)
    for name in [m for m in sys.modules if m.startswith(("observer.viz.", "meshcat."))]:
        monkeypatch.delitem(sys.modules, name)  # restored after the test
    module = runpy.run_path(str(ROOT / "examples" / "inspect_sweep.py"), run_name="example")
    assert module["main"](["--steps", "2", "--html", str(tmp_path / "sweep.html")]) == 2
    err = capsys.readouterr().err
    assert all(command in err for command in INSTALL_COMMANDS), err
    assert not (tmp_path / "sweep.html").exists()


@pytest.mark.parametrize(
    "script", ["track_square.py", "press_moving_wall.py", "navigate_vessel.py"]
)
def test_steering_example_returns_2_without_viz_extra(script, monkeypatch, capsys, tmp_path):
    """The closed-loop examples refuse a view before the run, with the install command."""
    import runpy

    monkeypatch.setitem(sys.modules, "meshcat", None)
    for name in [m for m in sys.modules if m.startswith(("observer.viz", "meshcat."))]:
        monkeypatch.delitem(sys.modules, name)  # restored after the test
    module = runpy.run_path(str(ROOT / "examples" / script), run_name="example")
    assert module["main"](["--seconds", "1.5", "--html", str(tmp_path / "run.html")]) == 2
    err = capsys.readouterr().err
    assert all(command in err for command in INSTALL_COMMANDS), err
    assert not (tmp_path / "run.html").exists()


def test_demo_without_viz_extra_prints_one_line(tmp_path):
    code = (
        "import sys\n"
        "sys.modules['meshcat'] = None\n"
        "from observer.demo import main\n"
        "raise SystemExit(main(['--meshcat', '--links', '10']))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 2, f"exit code {result.returncode}:\n{result.stderr}"
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and all(command in lines[0] for command in INSTALL_COMMANDS), lines


def test_demo_wall_sweep_estimates_the_simulated_force():
    # The simulator finds the wall's force; the observer, from noisy simulated sensors
    # (0.1 mm, 0.05 1/m, 1 %), must agree with it: about 1 mN of lateral error is this sensor
    # set's accuracy (README), 5 mN allows five of it.
    from observer.demo import wall_sweep

    rows = wall_sweep(n_links=30)
    touching = [row for row in rows if row["true_x"] < 0.0]
    free = [row for row in rows if row["true_x"] == 0.0]
    assert touching and free
    assert all(row["status"] == "no_contact" for row in free)
    for row in touching:
        assert row["status"] == "ok"
        assert abs(row["estimated_x"] - row["true_x"]) < 5e-3, row


def test_navigate_vessel_prints_its_table_and_records_html(tmp_path, capsys):
    """The vessel example: its table headless, and the run recorded to HTML with --html."""
    import runpy

    pytest.importorskip("meshcat")
    module = runpy.run_path(str(ROOT / "examples" / "navigate_vessel.py"), run_name="example")
    html = tmp_path / "vessel.html"
    assert module["main"](["--seconds", "0.3", "--html", str(html)]) == 0
    out = capsys.readouterr().out
    assert "tip error [mm]" in out and "contacts true/est." in out
    assert html.is_file() and html.stat().st_size > 1000
