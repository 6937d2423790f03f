"""``catheter calibrate``: simulated trials are recovered; hand-written and bad files."""

from __future__ import annotations

import json
from dataclasses import replace

import h5py
import numpy as np
import pytest

from models import Catheter, Section, Tendon
from models.trials import TrialsError, read_trials, simulate_trials
from observer.cli import main

EI = np.array([2.0e-3, 7.0e-4])  # true bending stiffness of the two sections [N*m^2]


def _catheter() -> Catheter:
    return Catheter(
        length=0.06,
        outer_diameter=3e-3,
        sections=[Section(0.025, EI[0], EI[0] / 1.3), Section(0.035, EI[1], EI[1] / 1.3)],
        tendons=[Tendon(offset=1.2e-3, angle=0.3), Tendon(offset=1.2e-3, angle=2.2, anchor=0.045)],
    )


@pytest.mark.parametrize("seed", range(2))
def test_calibrate_recovers_the_stiffnesses_within_2_percent(seed, tmp_path, capsys):
    # Data from a 60-link chain with 30 um tracker noise, fitted on 30 links from a nominal
    # catheter 30 % too stiff; the 2 % bound is the issue's, about 6 std of the fit.
    trials = simulate_trials(tmp_path / "bench.h5", _catheter(), rng=np.random.default_rng(seed))
    out = tmp_path / "my_catheter.yaml"
    assert main(["calibrate", str(trials), "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "sections[1].bending_stiffness" in printed and "friction_coefficient" in printed
    fitted = np.array([s.bending_stiffness for s in Catheter.from_yaml(out).sections])
    assert np.all(np.abs(fitted / EI - 1.0) < 0.02), f"seed {seed}: {fitted / EI - 1.0}"
    report = json.loads((tmp_path / "my_catheter.calibration.json").read_text())
    assert abs(report["motor"]["motor_constant"] / 0.05 - 1.0) < 0.02
    # 10 %: the bound for friction (the fit's std is about 3 %).
    assert abs(report["friction"]["friction_coefficient"] / 0.1 - 1.0) < 0.1
    assert np.allclose(report["registration"]["translation"], [0.1, -0.05, 0.02], atol=2e-3)


def _nominal() -> Catheter:
    """The truth's geometry, 30 % too stiff, without channel friction."""
    catheter = _catheter()
    sections = tuple(
        replace(
            s,
            bending_stiffness=1.3 * s.bending_stiffness,
            torsional_stiffness=1.3 * s.torsional_stiffness,
        )
        for s in catheter.sections
    )
    return replace(catheter, sections=sections)


def test_calibrate_fits_the_channel_friction_from_the_tendon_pulls(tmp_path, capsys):
    # The truth's channels have friction 0.1 in its load-deflection trials (and in the
    # capstan trials of friction/); the nominal has none.
    truth = _catheter()
    truth = replace(
        truth, tendons=tuple(replace(t, friction_coefficient=0.1) for t in truth.tendons)
    )
    trials = simulate_trials(
        tmp_path / "bench.h5", truth, rng=np.random.default_rng(0), nominal=_nominal()
    )
    out = tmp_path / "my_catheter.yaml"
    assert main(["calibrate", str(trials), "-o", str(out), "--channel-friction"]) == 0
    assert "tendons[].friction_coefficient" in capsys.readouterr().out
    fitted = Catheter.from_yaml(out)
    friction = [t.friction_coefficient for t in fitted.tendons]
    report = json.loads((tmp_path / "my_catheter.calibration.json").read_text())
    std = report["stiffness"]["channel_friction_std"]
    assert np.allclose(friction, report["stiffness"]["channel_friction"])
    assert abs(friction[0] - 0.1) < max(3.0 * std, 0.01), (friction, std)
    stiffness = np.array([s.bending_stiffness for s in fitted.sections])
    assert np.all(np.abs(stiffness / EI - 1.0) < 0.02), stiffness / EI - 1.0


def _hand_written(path, catheter_yaml=None, **changes):
    """A trials file written with plain h5py following docs/trials.md (mm and mA units)."""
    catheter = _catheter()
    chain = catheter.discretize(30)
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "catheter-trials"
        f.attrs["version"] = 1
        f.attrs["catheter"] = catheter_yaml or _yaml(catheter)
        s = np.linspace(0.01, 0.06, 6)
        eq = chain.solve_statics([0.0, 0.0], [])
        g = f.create_group("load_deflection/tip_push")
        g["tensions"] = [0.0, 0.0]
        g["load_arc_lengths"] = [0.06]
        g["load_forces"] = [[0.0, 0.0, 0.0]]
        g.create_dataset("arc_lengths", data=1e3 * s).attrs["units"] = "mm"
        positions = g.create_dataset("positions", data=changes.get("positions", eq.positions(s)))
        positions.attrs["std"] = 3e-5
        current = f.create_dataset("motor/current", data=[100.0, 200.0, 300.0, 400.0])
        current.attrs["units"] = "mA"
        f["motor/tension"] = changes.get("tension", [1.0, 2.0, 3.0, 4.0])
        f["motor"].attrs["pulley_diameter"] = 0.02
    return path


def _yaml(catheter):
    import yaml

    return yaml.safe_dump(catheter.to_dict(), sort_keys=False)


def test_a_hand_written_file_is_read(tmp_path):
    trials = read_trials(_hand_written(tmp_path / "hand.h5"))
    assert len(trials.load_deflection) == 1
    assert np.allclose(trials.load_deflection[0].arc_lengths[-1], 0.06)
    assert np.allclose(trials.motor.current, [0.1, 0.2, 0.3, 0.4])
    assert trials.friction is None and trials.registration is None


def _bad_files(tmp_path):
    not_hdf5 = tmp_path / "text.h5"
    not_hdf5.write_text("not HDF5")
    empty = tmp_path / "empty.h5"
    with h5py.File(empty, "w") as f:
        f.attrs["format"] = "catheter-trials"
        f.attrs["version"] = 1
        f.attrs["catheter"] = _yaml(_catheter())
    return [
        (not_hdf5, "not a readable HDF5 file"),
        (_hand_written(tmp_path / "shape.h5", positions=np.zeros((5, 3))), "expected shape"),
        (_hand_written(tmp_path / "nan.h5", tension=[1.0, np.nan, 3.0, 4.0]), "motor/tension"),
        (_hand_written(tmp_path / "yaml.h5", catheter_yaml="length: -1\n"), "catheter"),
        (empty, "no calibration group"),
    ]


def test_bad_files_each_give_a_clear_error(tmp_path, capsys):
    for path, message in _bad_files(tmp_path):
        with pytest.raises(TrialsError, match=message):
            read_trials(path)
        assert main(["calibrate", str(path), "-o", str(tmp_path / "x.yaml")]) == 2
        assert message in capsys.readouterr().err, path.name


def test_calibrate_has_help(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["calibrate", "--help"])
    assert exit_.value.code == 0 and "--torsion" in capsys.readouterr().out
