"""Drawing of contact simulations: obstacle meshes and poses, transported frames, contact arrows.

The geometry is pure numpy (checked against the obstacles' own signed distances); the viewer
part runs on an offline scene (no browser, no server) and is skipped without meshcat.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from models import (
    ContactSimulator,
    Environment,
    Plane,
    SimulatedContact,
    Sphere,
    Vessel,
    presets,
    scenarios,
)
from observer import InputError
from observer.viz import (
    contact_force_arrows,
    obstacle_mesh,
    obstacle_pose,
    simulated_chain_pose,
    transform_points,
    transported_frames,
    vessel_mesh,
)

TURN = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
OFFSET = np.array([0.004, -0.002, 0.003])  # [m]


def _arch() -> np.ndarray:
    return scenarios.arch_centerline(12e-3, 20e-3)


def _obstacles():
    return [
        Plane([0.01, 0.0, 0.03], [-1.0, 0.2, -0.3]),
        Sphere([0.0, 0.01, 0.02], 0.015, inside=True),
        Vessel(_arch(), 4e-3),
    ]


@pytest.mark.parametrize("moved", [False, True])
@pytest.mark.parametrize("index", range(3))
def test_meshes_at_their_pose_lie_on_the_obstacles_surface(index, moved):
    obstacle = _obstacles()[index]
    if moved:
        obstacle.move(offset=OFFSET, rotation=TURN)
        obstacle.move(offset=-0.5 * OFFSET)
    mesh = obstacle_mesh(obstacle, size=0.05)
    vertices = transform_points(obstacle_pose(obstacle), mesh.vertices)
    distance = obstacle.query(vertices).distance
    # Planes and spheres exactly (vertices are on the surface); the vessel's rings are exact
    # at its centreline points up to the closest-point iteration (1e-9 m).
    assert np.max(np.abs(distance)) < 1e-9, (mesh.kind, np.max(np.abs(distance)))
    assert mesh.faces.min() >= 0 and mesh.faces.max() < len(mesh.vertices)


def test_obstacle_pose_maps_the_initial_reference_point_to_the_current_one():
    sphere = Sphere([0.01, 0.0, 0.02], 0.01)
    sphere.move(offset=OFFSET, rotation=TURN)
    pose = obstacle_pose(sphere)
    assert np.allclose(pose[:3, :3], TURN)
    assert np.allclose(transform_points(pose, [[0.01, 0.0, 0.02]])[0], sphere.center)
    assert np.allclose(obstacle_pose(Sphere([0.0, 0.0, 0.0], 1.0)), np.eye(4))


def test_plane_square_has_the_asked_size_around_the_point():
    plane = Plane([0.0, 0.0, 0.03], [0.0, 0.0, -1.0])
    mesh = obstacle_mesh(plane, size=0.02)
    assert np.allclose(mesh.vertices.mean(axis=0), plane.point)
    assert np.allclose(np.ptp(mesh.vertices[:, :2], axis=0), 0.02)


def test_transported_frames_are_orthonormal_and_do_not_twist():
    s = np.linspace(0.0, 1.0, 200)
    helix = np.column_stack([np.cos(3 * s), np.sin(3 * s), 0.5 * s])
    tangents = np.gradient(helix, s, axis=0)
    frames = transported_frames(helix, tangents)
    identity = np.einsum("mji,mjk->mik", frames, frames)
    assert np.allclose(identity, np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(frames), 1.0)
    assert np.allclose(frames[:, :, 2], tangents / np.linalg.norm(tangents, axis=1)[:, None])
    # Rotation-minimizing: the normal's change has no component along the binormal (no spin
    # about the tangent), to the curve's sampling (h^2 of the turn per step).
    dn = np.diff(frames[:, :, 0], axis=0)
    spin = np.einsum("mi,mi->m", dn, frames[:-1, :, 1])
    assert np.max(np.abs(spin)) < 1e-4
    # A planar curve: the binormal stays normal to its plane.
    arc = np.column_stack([np.sin(s), np.zeros_like(s), np.cos(s)])
    planar = transported_frames(arc, np.gradient(arc, s, axis=0))
    assert np.allclose(np.abs(planar[:, 1, 1]), 1.0)  # the binormal's y component


def test_vessel_mesh_rings_follow_the_radius():
    vessel = Vessel(_arch(), np.linspace(3e-3, 5e-3, len(_arch())))
    mesh = vessel_mesh(vessel, n_sides=12, spacing=1e-3)
    rings = mesh.vertices.reshape(-1, 12, 3)
    assert rings.shape[0] == int(np.ceil(vessel.length / 1e-3)) + 1
    centre = rings.mean(axis=1)
    s = np.linspace(0.0, vessel.length, rings.shape[0])
    assert np.allclose(centre, vessel.point_at(s), atol=1e-12)
    radii = np.linalg.norm(rings - centre[:, None], axis=2)
    assert np.allclose(radii, vessel.radius_at(s)[:, None], rtol=1e-9)


def test_obstacle_mesh_refuses_other_objects():
    with pytest.raises(InputError, match="Plane, Sphere or Vessel"):
        obstacle_mesh("wall", size=0.01)
    with pytest.raises(InputError, match="size"):
        obstacle_mesh(_obstacles()[0], size=0.0)
    with pytest.raises(InputError, match="Obstacle"):
        obstacle_pose(object())


def test_contact_arrows_start_on_the_wall():
    contact = SimulatedContact(
        arc_length=0.04,
        position=np.array([0.001, 0.0, 0.04]),
        force=np.array([-0.1, 0.0, 0.02]),
        normal=np.array([-1.0, 0.0, 0.0]),
        penetration=0.0,
        sliding=False,
        obstacle=0,
    )
    (arrow,) = contact_force_arrows([contact], radius=1.5e-3)
    assert np.allclose(arrow.position, [0.0025, 0.0, 0.04])
    assert np.array_equal(arrow.force, contact.force) and arrow.arc_length == 0.04
    (centred,) = contact_force_arrows([contact])
    assert np.array_equal(centred.position, contact.position)
    with pytest.raises(InputError, match="radius"):
        contact_force_arrows([contact], radius=-1.0)


def test_simulated_chain_pose_puts_the_chain_at_the_exit():
    sim = ContactSimulator(presets.yaftian(), Environment([]), 20, insertion_range=(-0.01, 0.01))
    state = sim.solve([0.8, 0.0], insertion=-0.004, roll=0.7)
    shape = state.equilibrium
    s = np.linspace(0.0, shape.free_length, 7)
    in_chain = shape.configuration.positions(s + shape.exit_arc_length)
    moved = transform_points(simulated_chain_pose(shape), in_chain)
    assert np.allclose(moved, shape.positions(s), atol=1e-15)
    with pytest.raises(InputError, match="SimulatedShape"):
        simulated_chain_pose(object())


# ------------------------------------------------------------------------- viewer
meshcat = pytest.importorskip("meshcat", reason="the viz extra (meshcat) is not installed")


def _matrix(command):
    return np.array(command["matrix"]).reshape(4, 4).T


@pytest.fixture(scope="module")
def wall_run():
    scenario = scenarios.moving_wall(steps_per_period=4)
    simulator = scenario.simulator(n_links=20)
    return scenario, simulator, list(scenario.run(simulator))


def test_viewer_draws_the_environment_and_moves_it(wall_run):
    from observer.viz import Viewer

    scenario, simulator, results = wall_run
    viewer = Viewer(simulator.chain, server=False)
    names = viewer.add_environment(scenario.environment)
    assert names == ["obstacle_0"]
    path = viewer.root_path + "/environment/obstacle_0"
    assert viewer.scene.decoded(path)["object"]["geometries"]
    wall = scenario.environment.obstacles[0]
    scenario.move_obstacles(0.5)
    viewer.show_state(results[2][1], environment=scenario.environment)
    pose = _matrix(viewer.scene.decoded(path, "transform"))
    assert np.allclose(pose, obstacle_pose(wall))
    assert np.allclose(pose[:3, 3], 2 * scenario.motions[0].amplitude * wall.normal)
    scenario.reset()


def test_viewer_draws_contact_forces_as_arrows(wall_run):
    from observer.viz import Viewer

    scenario, simulator, results = wall_run
    _, state = results[2]
    (contact,) = state.contacts
    viewer = Viewer(simulator.chain, server=False, force_scale=0.05)
    viewer.show_state(state)
    shaft = _matrix(viewer.scene.decoded(viewer.root_path + "/live/true/0/shaft", "transform"))
    start = contact.position - 0.5 * scenario.catheter.outer_diameter * contact.normal
    assert np.allclose(shaft[:3, 3], start, atol=1e-12)
    direction = shaft[:3, 2] / np.linalg.norm(shaft[:3, 2])
    assert np.allclose(direction, contact.force / np.linalg.norm(contact.force), atol=1e-9)


def test_recording_animates_the_moving_wall(wall_run, tmp_path):
    from observer.viz import Viewer

    scenario, simulator, results = wall_run
    viewer = Viewer(simulator.chain, server=False)
    viewer.add_environment(scenario.environment)
    recording = viewer.recording(fps=4)
    for time, state in results:
        scenario.move_obstacles(time)
        recording.add_state(state, environment=scenario.environment)
    clips = recording.animation().clips
    wall_clip = [clip for path, clip in clips.items() if path.lower().endswith("obstacle_0")]
    assert len(wall_clip) == 1 and "position" in wall_clip[0].tracks
    positions = np.array(wall_clip[0].tracks["position"].values)
    expected = [scenario.motions[0].position(t) - scenario.motions[0].origin for t, _ in results]
    assert np.allclose(positions, expected, atol=1e-12)
    path = recording.save_html(tmp_path / "wall.html")
    assert path.stat().st_size > 0
    scenario.reset()


def test_show_state_refuses_what_is_not_a_state(wall_run):
    from observer.viz import Viewer

    _, simulator, results = wall_run
    viewer = Viewer(simulator.chain, server=False)
    with pytest.raises(InputError, match="SimulationState"):
        viewer.show_state(results[0][1].equilibrium)
