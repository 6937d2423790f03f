"""URDF export: accepted by an independent parser, reproducible, consistent with the chain."""

from __future__ import annotations

import dataclasses
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from models import Configuration, ParameterError, presets
from models.urdf import POINT_LINK_MASS, SHIPPED_LINKS, export_presets

URDF_DIR = Path(__file__).resolve().parents[1] / "urdf"


@pytest.mark.parametrize("name", sorted(presets.PRESETS))
def test_shipped_urdf_equals_fresh_export(name, tmp_path):
    export_presets(tmp_path)
    for suffix in (".urdf", ".yaml"):
        shipped = (URDF_DIR / f"{name}{suffix}").read_text()
        fresh = (tmp_path / f"{name}{suffix}").read_text()
        assert shipped == fresh, f"urdf/{name}{suffix} is stale: run python -m models.urdf urdf"


@pytest.mark.parametrize("name", sorted(presets.PRESETS))
def test_independent_parser_accepts_urdf(name):
    yourdfpy = pytest.importorskip("yourdfpy", reason="yourdfpy is in the dev extra")
    robot = yourdfpy.URDF.load(str(URDF_DIR / f"{name}.urdf"), build_scene_graph=True)
    assert robot.validate(), f"{name}: yourdfpy validation failed"
    chain = presets.PRESETS[name]().discretize(SHIPPED_LINKS)
    actuated = [j for j in robot.robot.joints if j.type == "revolute"]
    assert len(actuated) == chain.nv
    # Forward kinematics of the independent parser at a random configuration: the tip.
    q = np.random.default_rng(3).normal(scale=0.05, size=chain.nv)
    robot.update_cfg(q)
    tip_yourdfpy = robot.get_transform("tip", "base")[:3, 3]
    model = chain.model
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    tip_pin = data.oMf[model.getFrameId("tip")].translation
    np.testing.assert_allclose(tip_yourdfpy, tip_pin, atol=1e-12)


def test_pinocchio_model_matches_chain_geometry(two_section_catheter, rng):
    chain = two_section_catheter.discretize(20)
    model, data = chain.model, chain.model.createData()
    assert model.nq == model.nv == chain.nv
    q = rng.normal(scale=0.1, size=chain.nv)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    eq_like = chain.solve_statics([0.0, 0.0])  # straight: joints on the z axis
    np.testing.assert_allclose(eq_like.frames.origins[:, 2], chain.joint_arc_lengths, atol=1e-15)
    np.testing.assert_allclose(eq_like.tip_position, [0, 0, chain.catheter.length], atol=1e-15)
    # Tendon anchor frames sit at the channel offset on the link carrying the anchor.
    for j, tendon in enumerate(chain.catheter.tendons):
        frame = data.oMf[model.getFrameId(f"tendon_{j}_anchor")]
        link = int(chain.link_index(tendon.anchor))
        placement = data.oMi[int(chain.link_joint_id(link))]
        local = placement.actInv(frame).translation
        expected_z = tendon.anchor - chain.joint_arc_lengths[link]
        offset = tendon.offset * np.array([np.cos(tendon.angle), np.sin(tendon.angle)])
        np.testing.assert_allclose(local, [*offset, expected_z], atol=1e-15)


def test_link_masses_add_up(two_section_catheter):
    cat = two_section_catheter
    chain = cat.discretize(30)
    # The base stub (first half segment) is fixed and carries the rest of the mass.
    total = sum(cat.linear_density(i) * s.length for i, s in enumerate(cat.sections))
    stub = cat.linear_density(0) * chain.joint_arc_lengths[0]
    assert chain.link_masses.sum() + stub == pytest.approx(total, rel=1e-12)


def test_segments_align_with_sections_and_anchors(two_section_catheter):
    chain = two_section_catheter.discretize(50)
    for point in (0.025, 0.045):  # section end, tendon anchor
        assert np.min(np.abs(chain.segment_bounds - point)) < 1e-15
    assert chain.n_links == 50
    assert chain.segment_bounds[-1] == two_section_catheter.length


@pytest.mark.parametrize("torsion", [True, False])
def test_link_frames_match_pinocchio_placements(torsion):
    # link_frames reads the frames from the joint axes (with torsion); they must be
    # Pinocchio's own placements.
    import pinocchio as pin

    from models.kinematics import link_frames
    from tests.scenarios import long_catheter

    chain = long_catheter().discretize(23, torsion=torsion)
    data = chain.scratch_data()
    q = np.random.default_rng(1).normal(scale=0.2, size=chain.nv)
    pin.computeJointJacobians(chain.model, data, q)
    frames = link_frames(chain, data)
    placements = [data.oMi[i] for i in chain.link_joint_ids]
    np.testing.assert_array_equal(frames.origins, [m.translation for m in placements])
    np.testing.assert_allclose(frames.rotations, [m.rotation for m in placements], atol=1e-15)


# ---------------------------------------------------------------------------------- MuJoCo
#: Keeps the fixed ``tip`` link a body of its own (MuJoCo fuses static bodies into their parent
#: by default); MuJoCo reads this element from a URDF's robot element, other parsers ignore it.
MUJOCO_COMPILER = '<mujoco><compiler discardvisual="true" fusestatic="false"/></mujoco>'


def _mujoco_model(text):
    import mujoco

    text = re.sub(r"(<robot\b[^>]*>)", lambda m: m.group(1) + MUJOCO_COMPILER, text, count=1)
    return mujoco.MjModel.from_xml_string(text)


def _mujoco_qpos(model, chain, q):
    """Our joint angles in MuJoCo's qpos, matched by joint name (not by position)."""
    axes = "xyz"[: chain.dof_per_joint]
    qpos = np.full(model.nq, np.nan)
    for j in range(model.njnt):
        k, axis = re.fullmatch(r"joint_(\d+)_([xyz])", model.joint(j).name).groups()
        qpos[model.jnt_qposadr[j]] = q[int(k) * chain.dof_per_joint + axes.index(axis)]
    assert not np.isnan(qpos).any(), "a MuJoCo coordinate has no joint of ours"
    return qpos


@pytest.mark.parametrize("name", sorted(presets.PRESETS))
def test_mujoco_loads_urdf_with_our_kinematics(name):
    mujoco = pytest.importorskip("mujoco", reason="mujoco is in the dev extra")
    chain = presets.PRESETS[name]().discretize(SHIPPED_LINKS)
    # The shipped file as it is, with MuJoCo's defaults: one hinge per revolute joint.
    plain = mujoco.MjModel.from_xml_path(str(URDF_DIR / f"{name}.urdf"))
    assert plain.nv == plain.nq == chain.nv, f"{name}: MuJoCo nv {plain.nv}, ours {chain.nv}"
    model = _mujoco_model((URDF_DIR / f"{name}.urdf").read_text())
    assert model.nv == chain.nv
    links = [model.body(f"link_{k}").id for k in range(chain.n_links)]
    # Link masses as ours to the URDF's 12 digits (the statics weigh chain.link_masses).
    np.testing.assert_allclose(model.body_mass[links], chain.link_masses, rtol=1e-11)
    data = mujoco.MjData(model)
    # Rest shape, then a random small configuration (sd 0.05 rad per joint). Tolerance: the
    # URDF holds offsets to 12 significant digits (at most 2e-13 m each); float round-off over
    # 150 joints stays near 1e-15 m and 1e-14 in the rotations.
    q_random = np.random.default_rng(7).normal(scale=0.05, size=chain.nv)
    for q in (chain.neutral(), q_random):
        data.qpos[:] = _mujoco_qpos(model, chain, q)
        mujoco.mj_forward(model, data)
        ours = Configuration(chain, q)
        np.testing.assert_allclose(data.body("tip").xpos, ours.tip_position, rtol=0, atol=1e-12)
        np.testing.assert_allclose(data.xpos[links], ours.frames.origins, rtol=0, atol=1e-12)
        rotations = data.xmat[links].reshape(-1, 3, 3)
        np.testing.assert_allclose(rotations, ours.frames.rotations, rtol=0, atol=1e-12)
    assert np.linalg.norm(ours.tip_position - [0, 0, chain.catheter.length]) > 1e-3, (
        "the random configuration must bend the chain, or the check is the rest shape again"
    )


def test_statics_ignore_urdf_inertias(monkeypatch):
    # Gravity weighs chain.link_masses; the URDF's nominal point-link masses play no part, so
    # making them 1 kg each (1e5 times the whole catheter) changes no equilibrium.
    gravity = [0.0, -9.81, 0.0]
    reference = presets.yaftian().discretize(20)
    assert reference.model.nv == reference.nv  # built with the shipped point-link mass
    monkeypatch.setattr("models.urdf.POINT_LINK_MASS", 1.0)
    heavy = presets.yaftian().discretize(20)
    masses = [inertia.mass for inertia in heavy.model.inertias]
    assert max(masses) == 1.0 and POINT_LINK_MASS < 1e-9, "the patch must reach the model"
    eq_reference = reference.solve_statics([0.3, 0.0], gravity=gravity)
    eq_heavy = heavy.solve_statics([0.3, 0.0], gravity=gravity)
    np.testing.assert_array_equal(eq_heavy.q, eq_reference.q)


# ---------------------------------------------------------------------------------- names
@pytest.mark.parametrize(
    "name",
    ['evil" extra="1', 'it\'s <a> & "b"', "two\nlines\tand tab", "k\u00e4theter \u2013 \U0001f600"],
)
def test_robot_name_round_trips(name):
    catheter = dataclasses.replace(presets.yaftian(), name=name)
    chain = catheter.discretize(4)
    robot = ET.fromstring(chain.urdf_string().encode())
    assert robot.tag == "robot"
    assert robot.attrib == {"name": name}, "the name must be one attribute, read back unchanged"
    assert chain.model.name == name
    assert chain.model.nv == chain.nv


@pytest.mark.parametrize("name", ["nul\x00byte", "bell\x07", "\ud800"])
def test_robot_name_that_xml_cannot_hold_is_refused(name):
    chain = dataclasses.replace(presets.yaftian(), name=name).discretize(4)
    with pytest.raises(ParameterError, match="catheter name"):
        chain.urdf_string()
