"""The recording format: reading, writing, streaming, and each bad file's error."""

from __future__ import annotations

import re
import shutil
import tracemalloc
from pathlib import Path

import h5py
import numpy as np
import pytest

from models import presets, scenarios
from models.recording import Recording, RecordingError, RecordingWriter, simulate_recording
from observer import ContactObserver, ShapeMeasurement
from observer.batch import EstimateOptions, estimate_file, observer_for

DOCS = Path(__file__).resolve().parents[1] / "docs" / "recording.md"


@pytest.fixture(scope="module")
def simulated(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "press.h5"
    return simulate_recording(path, scenarios.press_wall(steps=8), rng=np.random.default_rng(1))


def test_simulated_recording_reads_back_what_the_simulation_gave(simulated):
    scenario = scenarios.press_wall(steps=8)
    states = [state for _, state in scenario.run()]
    with Recording(simulated) as rec:
        assert rec.n_frames == 8 and rec.n_tendons == 2
        assert rec.catheter == presets.yaftian()
        np.testing.assert_allclose(rec.times, scenario.times)
        truth = rec.contact_track("truth")
        frames = list(rec.iter_frames(block=3))  # blocks that do not divide F
    assert [f.index for f in frames] == list(range(8))
    for k, state in enumerate(states):
        assert truth.count[k] == len(state.contacts)
        np.testing.assert_allclose(truth.total_force[k], state.total_contact_force, atol=1e-15)
        # Sensor noise is 0.1 mm: a frame 5 sigma away from the truth is not this frame.
        true_tip = state.equilibrium.tip_position
        assert np.linalg.norm(frames[k].tip_position - true_tip) < 5 * np.sqrt(3) * 1e-4


def _docs_block() -> str:
    (block,) = re.findall(r"^```python\n(.*?)^```", DOCS.read_text(), re.MULTILINE | re.DOTALL)
    return block


def test_hand_written_recording_from_the_docs_is_read_and_estimated(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(_docs_block(), "docs/recording.md", "exec"), {})
    with Recording("my_recording.h5") as rec:
        assert rec.catheter.name == "my_catheter"
        frame = next(rec.iter_frames())
        np.testing.assert_allclose(frame.arc_lengths[-1], 0.04)  # mm converted to m
        np.testing.assert_allclose(frame.positions[-1], [0.0, 0.0, 0.04])
    summary = estimate_file("my_recording.h5", "out.h5", EstimateOptions(max_contacts=1))
    # A straight, untensioned, unloaded catheter: nothing touches it.
    assert summary.statuses == {"no_contact": 5}, summary.statuses


def test_iter_frames_equals_the_python_api_frame_by_frame(simulated, tmp_path):
    options = EstimateOptions(max_contacts=2)
    estimate_file(simulated, tmp_path / "out.h5", options)
    with Recording(tmp_path / "out.h5") as rec:
        track = rec.contact_track("estimate")
        observer = ContactObserver(rec.catheter, max_contacts=2)
        for frame in rec.iter_frames():
            shape = ShapeMeasurement(**frame.shape_measurement())
            estimate = observer.estimate(frame.tensions, shape, tension_std=frame.tension_std)
            k = frame.index
            assert track.status[k] == estimate.status.value
            assert track.count[k] == len(estimate.contacts)
            for i, contact in enumerate(estimate.contacts):
                np.testing.assert_array_equal(track.forces[k, i], contact.force)
                np.testing.assert_array_equal(track.arc_lengths[k, i], contact.arc_length)
    assert isinstance(observer_for(presets.yaftian(), options), ContactObserver)


def test_writer_round_trip_with_motor_currents(tmp_path):
    catheter = presets.yaftian()
    s = np.linspace(0.01, 0.04, 4)
    with RecordingWriter(tmp_path / "w.h5", catheter, 0.02, arc_lengths=s) as out:
        for k in range(3):
            out.append(0.5 * k, [0.1 * k, 0.0], positions=np.c_[0 * s, 0 * s, s])
    with h5py.File(tmp_path / "w.h5", "r+") as f:  # the same values as currents
        currents = f["tensions"][()] / 0.5  # [A]; 0.5 N/A = 0.01 N*m/A / 0.02 m
        del f["tensions"]
        f["motor_current"] = currents
        f["motor_current"].attrs.update(relative_std=0.02, torque_constant=0.01, pulley_radius=0.02)
    with Recording(tmp_path / "w.h5") as rec:
        assert rec.tension_source == "motor_current"
        tensions = np.array([f.tensions for f in rec.iter_frames()])
    np.testing.assert_allclose(tensions[:, 0], [0.0, 0.1, 0.2], rtol=1e-12)


def _big_recording(path: Path, frames: int, points: int) -> None:
    s = np.linspace(0.005, 0.04, points)
    with h5py.File(path, "w") as f:
        f.attrs.update(format="catheter-recording", version=1)
        f.attrs["catheter"] = _yaml()
        f["time"] = np.arange(frames) * 1e-3
        f.create_dataset("tensions", (frames, 2), dtype="f8", fillvalue=0.1)
        f["tensions"].attrs["relative_std"] = 0.01
        f["shape/arc_lengths"] = s
        positions = f.create_dataset("shape/positions", (frames, points, 3), dtype="f8")
        positions.attrs["std"] = 1e-4
        block = np.zeros((10_000, points, 3))
        block[:, :, 2] = s
        for first in range(0, frames, len(block)):
            positions[first : first + len(block)] = block


def test_reading_1e5_frames_is_streamed_in_bounded_memory(tmp_path):
    frames, points = 100_000, 16
    _big_recording(tmp_path / "big.h5", frames, points)
    data_bytes = frames * points * 3 * 8  # 38 MB of positions
    tracemalloc.start()
    try:
        count = 0
        with Recording(tmp_path / "big.h5") as rec:
            for frame in rec.iter_frames():
                count += 1
                last = frame.positions[-1, 2]
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert count == frames and last == pytest.approx(0.04)
    # A block of 1024 frames is 0.4 MB of positions; the times are 0.8 MB. 4 MB leaves room
    # for both and h5py's buffers, and is a tenth of the data.
    assert peak < 4e6 < data_bytes / 9, f"peak {peak / 1e6:.1f} MB reading {data_bytes / 1e6} MB"


# ------------------------------------------------------------------------------- bad files
def _yaml() -> str:
    return _docs_block().split('"""')[1]


@pytest.fixture
def good(tmp_path) -> Path:
    path = tmp_path / "good.h5"
    with h5py.File(path, "w") as f:
        f.attrs.update(format="catheter-recording", version=1, catheter=_yaml())
        f["time"] = [0.0, 0.1, 0.2]
        f["tensions"] = np.zeros((3, 2))
        f["tensions"].attrs["relative_std"] = 0.01
        f["tip/position"] = np.tile([0.0, 0.0, 0.04], (3, 1))
        f["tip/position"].attrs["std"] = 1e-4
    with Recording(path):  # it is valid: each test below breaks one thing
        pass
    return path


def _edit(path: Path, change) -> Path:
    with h5py.File(path, "r+") as f:
        change(f)
    return path


def _replace(name: str, values, **attrs):
    def change(f):
        old = dict(f[name].attrs)
        del f[name]
        f[name] = values
        f[name].attrs.update({**old, **attrs})

    return change


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (_replace("time", [0.0, np.nan, 0.2]), r"time: NaN or infinite value at frame 1"),
        (_replace("time", [0.0, 0.2, 0.2]), r"time: expected strictly increasing times, frame 2"),
        (
            _replace("tensions", np.zeros((3, 3))),
            r"tensions: expected shape \(3, 2\), got \(3, 3\)",
        ),
        (_replace("tip/position", np.zeros((3, 2))), r"tip/position: expected shape \(3, 3\)"),
        (_replace("time", [0.0, 0.1, 0.2], units="hours"), r"time: unknown units 'hours'"),
        (_replace("tip/position", np.zeros((3, 3)), units="inch"), r"tip/position: unknown units"),
        (lambda f: f.attrs.__setitem__("catheter", "length: -1\n"), r"catheter: missing field"),
        (
            lambda f: f.attrs.__setitem__("catheter", _yaml().replace("0.04,", "-0.04,")),
            r"catheter: sections\[0\]\.length",
        ),
        (lambda f: f.attrs.__setitem__("catheter", "a: &x [1]\nb: *x\n"), r"anchors and aliases"),
        (lambda f: f.attrs.__delitem__("catheter"), r"attribute 'catheter': missing"),
        (lambda f: f.attrs.__setitem__("format", "pickle"), r"attribute 'format'"),
        (lambda f: f.__delitem__("tensions"), r"tensions / motor_current: expected exactly one"),
        (lambda f: f["tip/position"].attrs.__delitem__("std"), r"tip/position: missing attribute"),
        (lambda f: f.__delitem__("tip"), r"no shape data"),
    ],
)
def test_each_bad_file_gives_an_error_naming_the_field(good, change, message):
    _edit(good, change)
    with pytest.raises(RecordingError, match=message):
        Recording(good)


def test_nan_in_a_measurement_names_the_dataset_and_the_frame(good):
    _edit(good, _replace("tip/position", [[0, 0, 0.04], [0, np.nan, 0.04], [0, 0, 0.04]]))
    with (
        Recording(good) as rec,
        pytest.raises(RecordingError, match="tip/position: NaN .* frame 1"),
    ):
        list(rec.iter_frames())


def test_truncated_and_non_hdf5_files_are_refused(good, tmp_path):
    truncated = tmp_path / "truncated.h5"
    shutil.copyfile(good, truncated)
    data = truncated.read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError, match="not a readable HDF5 file"):
        Recording(truncated)
    text = tmp_path / "notes.h5"
    text.write_text("time,tension\n0,0.1\n")
    with pytest.raises(RecordingError, match="not a readable HDF5 file"):
        Recording(text)
    with pytest.raises(RecordingError, match="no such file"):
        Recording(tmp_path / "missing.h5")
