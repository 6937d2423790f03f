"""Viewer logic: what is sent to Meshcat, and when (offline scene; one test with a server)."""

from __future__ import annotations

import os
import re
import struct
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

meshcat = pytest.importorskip("meshcat", reason="the viz extra (meshcat) is not installed")

from models import PointLoad, StaticsSolver, presets  # noqa: E402
from observer import InputError, MissingDependencyError  # noqa: E402
from observer.viz import (  # noqa: E402
    ForceArrow,
    MirrorWindow,
    Viewer,
    chain_nodes,
    ellipsoid_pose,
    sample_arc_lengths,
    smooth_backbone,
    tendon_polyline,
    tube_mesh,
)

N_LINKS = 20


@pytest.fixture(scope="module")
def chain():
    return presets.yaftian().discretize(N_LINKS)


@pytest.fixture(scope="module")
def equilibria(chain):
    solver = StaticsSolver(chain)
    load = PointLoad(0.04, force=[-0.1, 0.05, 0.0])
    return [solver.solve([t, 0.0], loads=[load]) for t in (0.0, 0.75, 1.5)]


def _array(attribute):
    """Decode a three.js buffer attribute as the viewer packed it."""
    dtype = {"Float32Array": np.float32, "Uint16Array": np.uint16, "Uint32Array": np.uint32}
    data = attribute["array"]
    raw = data.data if hasattr(data, "data") else data
    return np.frombuffer(raw, dtype=dtype[attribute["type"]]).reshape(-1, attribute["itemSize"])


def _matrix(command):
    return np.array(command["matrix"]).reshape(4, 4).T


class _CountingWindow(MirrorWindow):
    """An offline window that counts the commands it records, by type."""

    def __init__(self):
        super().__init__(None)
        self.counts = {}

    def send(self, command):
        kind = command.lower()["type"]
        self.counts[kind] = self.counts.get(kind, 0) + 1
        super().send(command)


def _viewer(chain, **options):
    window = _CountingWindow()
    vis = meshcat.Visualizer(window=window)
    return Viewer(chain, vis, **options), window


def test_tube_sent_to_meshcat_is_the_swept_mesh(chain, equilibria):
    viewer, _ = _viewer(chain)
    eq = equilibria[-1]
    viewer.show(eq)
    tube = viewer.scene.decoded(viewer.root_path + "/live/tube")["object"]
    geometry = tube["geometries"][0]
    assert geometry["type"] == "BufferGeometry"
    vertices = _array(geometry["data"]["attributes"]["position"])
    faces = _array(geometry["data"]["index"]).reshape(-1, 3)
    nodes_s = np.concatenate([[0.0], chain.joint_arc_lengths, [0.04]])
    nodes, pieces = chain_nodes(eq.frames.origins, eq.frames.rotations, chain.link_lengths[-1])
    backbone = smooth_backbone(nodes_s, nodes, pieces, sample_arc_lengths(nodes_s, 3))
    expected = tube_mesh(backbone, 1.5e-3, 16)
    # float32 on the wire: 1e-7 relative of a 40 mm scene is 4 nm.
    np.testing.assert_allclose(vertices, expected.vertices, atol=1e-8)
    np.testing.assert_array_equal(faces, expected.faces)
    rings = vertices[: expected.n_rings * 16].reshape(expected.n_rings, 16, 3)
    radius = np.linalg.norm(rings - backbone.positions[:, None], axis=2)
    np.testing.assert_allclose(radius, 1.5e-3, rtol=1e-5)


def test_tendon_lines_sent_are_the_channels_at_their_offsets():
    # A catheter whose second tendon stops half-way: its line must stop at the anchor.
    from models import Catheter, Section, Tendon

    catheter = Catheter(
        length=0.04,
        outer_diameter=3e-3,
        sections=[Section(0.02, 1e-3, 8e-4), Section(0.02, 6e-4, 5e-4)],
        tendons=[Tendon(1.4e-3, angle=0.0), Tendon(1.0e-3, angle=2.0, anchor=0.02)],
    )
    chain = catheter.discretize(N_LINKS)
    eq = chain.solve_statics([0.5, 0.8], loads=[PointLoad(0.03, force=[0.0, 0.05, 0.0])])
    viewer, _ = _viewer(chain)
    viewer.show(eq)
    lines = viewer.scene.decoded(viewer.root_path + "/live/tendons")["object"]
    assert lines["object"]["type"] == "LineSegments"
    points = _array(lines["geometries"][0]["data"]["attributes"]["position"])
    nodes_s = np.concatenate([[0.0], chain.joint_arc_lengths, [0.04]])
    nodes, pieces = chain_nodes(eq.frames.origins, eq.frames.rotations, chain.link_lengths[-1])
    s = sample_arc_lengths(nodes_s, 3, extra=[0.02])
    backbone = smooth_backbone(nodes_s, nodes, pieces, s)
    expected = []
    for tendon in catheter.tendons:
        keep = s <= tendon.anchor + 1e-12
        sub = backbone._replace(
            arc_lengths=s[keep], positions=backbone.positions[keep], frames=backbone.frames[keep]
        )
        channel = tendon_polyline(sub, tendon.offset, tendon.angle_at(s[keep]))
        expected.append(np.stack([channel[:-1], channel[1:]], axis=1).reshape(-1, 3))
    np.testing.assert_allclose(points, np.concatenate(expected), atol=1e-8)  # float32 on the wire
    # The two-section tube is coloured per vertex, two colours.
    tube = viewer.scene.decoded(viewer.root_path + "/live/tube")["object"]
    colors = _array(tube["geometries"][0]["data"]["attributes"]["color"])
    assert len(np.unique(colors, axis=0)) == 2 and tube["materials"][0]["vertexColors"]


def test_frame_updates_send_only_buffers_and_transforms(chain, equilibria):
    viewer, window = _viewer(chain)
    viewer.show(equilibria[0])  # first frame creates the arrow and its label
    window.counts.clear()
    for eq in equilibria[1:]:
        viewer.show(eq)
    # Per frame: the tube and the tendons (vertex buffers) as objects; the tip frame, the
    # arrow's shaft, head and label as transforms; the status label, whose text changes with
    # the tension, as a small sprite and its transform. The load's label text is unchanged.
    assert window.counts == {"set_object": 2 * 3, "set_transform": 2 * 5}


def test_arrow_transforms_place_the_force_at_its_point(chain, equilibria):
    viewer, _ = _viewer(chain, force_scale=0.1)
    eq = equilibria[1]
    viewer.show(eq)
    root = viewer.root_path + "/live/true/0"
    shaft = _matrix(viewer.scene.decoded(root + "/shaft", "transform"))
    head = _matrix(viewer.scene.decoded(root + "/head", "transform"))
    force = np.array([-0.1, 0.05, 0.0])
    np.testing.assert_allclose(shaft[:3, 3], eq.tip_position, atol=1e-15)
    head_length = 1.2 * 3e-3
    apex = head[:3, :3] @ [0.0, 0.0, head_length] + head[:3, 3]
    np.testing.assert_allclose(apex, eq.tip_position + 0.1 * force, atol=1e-12)
    label = viewer.scene.decoded(root + "/label")["object"]
    assert label["textures"][0]["text"] == "true 0.112 N"


def test_estimated_contacts_get_ellipsoids_and_labels(chain, equilibria):
    viewer, _ = _viewer(chain)
    eq = equilibria[1]
    covariance = np.diag([4e-4, 1e-4, 9e-4])
    estimate = SimpleNamespace(
        position=eq.tip_position, force=np.array([-0.09, 0.05, 0.0]), force_covariance=covariance
    )
    viewer.show(eq, estimated_contacts=[estimate, {"position": [0, 0, 0.02], "force": [0, 0.1, 0]}])
    root = viewer.root_path + "/live/estimated"
    pose = _matrix(viewer.scene.decoded(root + "/0/ellipsoid", "transform"))
    expected = ellipsoid_pose(eq.tip_position + 0.05 * estimate.force, covariance, 0.05)
    np.testing.assert_allclose(pose, expected, atol=1e-15)
    text = viewer.scene.decoded(root + "/0/label")["object"]["textures"][0]["text"]
    sigma = np.sqrt(np.array([0.09, -0.05, 0]) @ covariance @ [0.09, -0.05, 0]) / np.hypot(
        0.09, 0.05
    )
    assert text == f"est. {np.hypot(0.09, 0.05):.3f} \u00b1 {sigma:.3f} N"
    # The second estimate has no covariance: its ellipsoid is hidden.
    hidden = viewer.scene.decoded(root + "/1/ellipsoid", "property:visible")
    assert hidden["value"] is False
    # One estimate fewer next frame: its slot is hidden, not deleted.
    viewer.show(eq, estimated_contacts=[estimate])
    assert viewer.scene.decoded(root + "/1", "property:visible")["value"] is False
    assert viewer.scene.find(root + "/1/shaft").object is not None


def test_contact_like_inputs_are_checked(chain, equilibria):
    viewer, _ = _viewer(chain)
    with pytest.raises(InputError, match=r"estimated_contacts\[0\]"):
        viewer.show(equilibria[0], estimated_contacts=[SimpleNamespace(position=[0, 0, 0])])
    with pytest.raises(InputError, match=r"true_contacts\[0\]: force"):
        viewer.show(equilibria[0], true_contacts=[{"position": [0, 0, 0], "force": [1, 2]}])
    with pytest.raises(InputError, match="origins_in_base"):
        viewer.update(np.zeros((N_LINKS + 1, 3)), np.zeros((N_LINKS + 1, 3, 3)))
    other = presets.yaftian().discretize(N_LINKS + 5).solve_statics([0.1, 0.0])
    with pytest.raises(InputError, match="links"):
        viewer.show(other)
    with pytest.raises(InputError, match="color_by"):
        Viewer(chain, server=False, color_by="rainbow")


def test_follower_load_is_drawn_in_the_base_frame(chain):
    eq = chain.solve_statics([1.5, 0.0], loads=[PointLoad(0.04, force=[0.1, 0, 0], follower=True)])
    viewer, _ = _viewer(chain)
    viewer.show(eq)
    shaft = _matrix(viewer.scene.decoded(viewer.root_path + "/live/true/0/shaft", "transform"))
    np.testing.assert_allclose(shaft[:3, 2] / np.linalg.norm(shaft[:3, 2]), eq.tip_rotation[:, 0])


def test_moment_colouring_follows_the_bending_moment(chain):
    # A tip force bends a cantilever with a moment growing linearly toward the base.
    eq = chain.solve_statics([0.0, 0.0], loads=[PointLoad(0.04, force=[0.05, 0, 0])])
    viewer, _ = _viewer(chain, color_by="moment", moment_scale=0.05 * 0.04)
    viewer.show(eq)
    geometry = viewer.scene.decoded(viewer.root_path + "/live/tube")["object"]["geometries"][0]
    colors = _array(geometry["data"]["attributes"]["color"])[:-2].reshape(-1, 16, 3)[:, 0]
    lightness = colors @ [0.2126, 0.7152, 0.0722]
    assert lightness[0] > 0.8 and lightness[-1] < 0.2  # yellow at the base, dark at the tip
    assert np.all(np.diff(lightness) <= 1e-6)


def test_environment_targets_and_trajectories(chain, tmp_path):
    viewer, _ = _viewer(chain)
    viewer.add_plane("wall", [0.01, 0, 0.02], [1, 0, 0], 0.03)
    viewer.add_sphere("ball", [0.0, 0.01, 0.03], 0.004)
    viewer.add_box("block", [0.0, -0.01, 0.03], [0.01, 0.005, 0.02], rotation=np.eye(3))
    stl = tmp_path / "tri.stl"
    triangle = struct.pack("<12f", 0, 0, 1, 0, 0, 0, 10, 0, 0, 0, 10, 0) + b"\0\0"
    stl.write_bytes(b"\0" * 80 + struct.pack("<I", 1) + triangle)
    viewer.add_mesh("stl", stl, scale=1e-3)
    obj = tmp_path / "tri.obj"
    obj.write_text("v 0 0 0\nv 10 0 0\nv 0 10 0\nf 1 2 3\n")
    viewer.add_mesh("obj", obj, scale=1e-3)
    viewer.add_mesh("array", np.eye(3), faces=[[0, 1, 2]])
    viewer.set_targets("goal", [[0.01, 0, 0.035], [0.012, 0, 0.036]])
    viewer.set_trajectory("path", [[0, 0, 0.04], [0.005, 0, 0.039], [0.01, 0, 0.037]])
    paths = viewer.scene.paths()
    root = viewer.root_path
    for name in ("wall", "ball", "block", "stl", "obj", "array"):
        assert f"{root}/environment/{name}" in paths
    stl_object = viewer.scene.decoded(f"{root}/environment/stl")["object"]
    assert stl_object["geometries"][0]["format"] == "stl"
    scale = _matrix(viewer.scene.decoded(f"{root}/environment/stl", "transform"))
    np.testing.assert_allclose(np.diag(scale)[:3], 1e-3)
    target = viewer.scene.decoded(f"{root}/targets/goal")["object"]["geometries"][0]
    assert len(_array(target["data"]["attributes"]["position"])) == 2 * 52  # two spheres
    viewer.remove("wall")
    assert f"{root}/environment/wall" not in viewer.scene.paths()
    (tmp_path / "mesh.ply").write_text("ply\n")
    with pytest.raises(InputError, match="stl or .obj"):
        viewer.add_mesh("bad", tmp_path / "mesh.ply")
    with pytest.raises(InputError, match="no such mesh file"):
        viewer.add_mesh("bad", tmp_path / "missing.stl")
    with pytest.raises(InputError, match="faces"):
        viewer.add_mesh("bad", np.eye(3), faces=[[0, 1, 3]])


def test_camera_shifts_root_to_the_target(chain):
    viewer, _ = _viewer(chain)
    viewer.set_camera([0.1, -0.2, 0.05], target=[0.01, 0.0, 0.02])
    root = _matrix(viewer.scene.decoded(viewer.root_path, "transform"))
    np.testing.assert_allclose(root[:3, 3], [-0.01, 0.0, -0.02])
    camera = viewer.scene.decoded("/Cameras/default/rotated/<object>", "property:position")
    np.testing.assert_allclose(camera["value"], [0.09, 0.03, 0.2])  # y-up camera frame


def test_recording_animates_frame_visibility(chain, equilibria, tmp_path):
    viewer, _ = _viewer(chain)
    recording = viewer.recording(fps=4)
    for eq in equilibria:
        recording.add(eq)
    path = recording.save_html(tmp_path / "session.html")
    command = viewer.scene.decoded("/", "animation")
    assert command["type"] == "set_animation" and command["options"]["play"] is True
    clips = {a["path"]: a["clip"] for a in command["animations"]}
    assert len(clips) == 3
    for k in range(3):
        clip = clips[recording.frame_path(k)]
        (track,) = clip["tracks"]
        assert clip["fps"] == 4 and track["name"] == ".visible" and track["type"] == "boolean"
        keys = {key["time"]: key["value"] for key in track["keys"]}
        # Frame k shows during [k, k + 1) frames; the last one stays at the end.
        assert keys[k] is True and keys.get(k + 1, True) is (k == 2) and keys[3] is (k == 2)
        assert keys[0] is (k == 0)
    assert recording.duration == pytest.approx(0.75)
    text = path.read_text(encoding="utf-8")
    assert "MeshCat.Viewer" in text and "handle_command_bytearray" in text
    # Self-contained: no external script or stylesheet, no network address to load.
    assert "<script src" not in text and "<link" not in text
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", text)
    assert viewer.scene.decoded(viewer.root_path + "/live", "property:visible")["value"] is False
    recording.discard()
    assert viewer.scene.find(viewer.root_path + "/recording") is None


def test_viewer_from_catheter_and_offline_url():
    viewer = Viewer(presets.yaftian(), server=False, n_links=12)
    assert viewer.chain.n_links == 12 and viewer.url is None
    viewer.close()  # nothing to stop


def test_live_server_on_loopback_receives_the_scene(chain, equilibria):
    start = time.perf_counter()
    viewer = Viewer(chain, timeout=10.0)
    try:
        assert viewer.url.startswith("http://127.0.0.1:")
        viewer.show(
            equilibria[1], estimated_contacts=[ForceArrow(equilibria[1].tip_position, [0, 0.1, 0])]
        )
        served = viewer._window.inner.get_scene()  # the server's own static page
        assert "MeshCat.Viewer" in served and served.count("fetch(") > 10
        process = viewer._owned_server.server_proc
    finally:
        viewer.close()
    assert process.poll() is not None  # the server is stopped
    assert time.perf_counter() - start < 20.0


def test_missing_meshcat_names_the_extra():
    code = (
        "import sys; sys.modules['meshcat'] = None\n"
        "import observer.viz as viz\n"
        "viz.tube_mesh  # pure geometry still imports\n"
        "try:\n"
        "    from observer.viz import Viewer\n"
        "except ImportError as error:\n"
        "    print(type(error).__name__, error)\n"
    )
    root = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    result = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
        env=env,
    )
    assert result.stdout.startswith(MissingDependencyError.__name__)
    assert len(result.stdout.strip().splitlines()) == 1, "the message is one line"
    for command in ('pip install "catheter-observer[viz]"', 'pip install ".[viz]"'):
        assert command in result.stdout, f"the message must name {command}"


def test_example_runs_headless_and_writes_the_recording(tmp_path, capsys):
    import runpy

    example = Path(__file__).resolve().parents[1] / "examples" / "inspect_sweep.py"
    module = runpy.run_path(str(example), run_name="inspect_sweep")
    html = tmp_path / "sweep.html"
    assert module["main"](["--links", "10", "--steps", "3", "--html", str(html)]) == 0
    out = capsys.readouterr().out
    rows = [line.split("|") for line in out.splitlines() if line[:4].strip().isdigit()]
    assert len(rows) == 3
    for row in rows:  # the observer's estimate is within 10 % of the applied tip force
        applied, estimated = float(row[3]), float(row[4])
        assert abs(estimated - applied) < 0.1 * applied, f"estimated {estimated} N vs {applied} N"
    assert "recording of 3 frames" in out and html.stat().st_size > 500_000  # bundle inlined
