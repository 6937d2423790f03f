"""URDF export: accepted by an independent parser, reproducible, consistent with the chain."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from models import presets
from models.urdf import SHIPPED_LINKS, export_presets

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
