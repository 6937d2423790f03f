"""Camera shape input: centrelines extracted from synthetic images, then fed to the observer.

Images are rendered from shapes of a 60-link chain (finer than the observer's 50 links) as a
thick line of the catheter's diameter, blurred and noisy; the extraction never sees the shape.
"""

from __future__ import annotations

import numpy as np
import pytest

from models import PointLoad, presets
from observer import (
    ContactObserver,
    EstimateStatus,
    ImageFrame,
    InputError,
    extract_centerline,
    render_catheter_image,
)

CATHETER = presets.yaftian()
#: 0.15 mm per pixel: the 40 mm catheter spans 267 pixels, its 3 mm diameter 20 pixels.
FRAME = ImageFrame(pixel_size=1.5e-4, base_pixel=(299.0, 150.0))
SHAPE = (300, 300)
DENSE = np.linspace(0.0, CATHETER.length, 400)
SAMPLES = np.linspace(CATHETER.length / 20, CATHETER.length, 20)
#: (tensions [N], lateral tip force [N]) of the rendered shapes: bent both ways, by tendons,
#: by a tip force, and by both against each other.
CASES = [([1.5, 0.0], 0.0), ([0.0, 1.2], 0.1), ([1.0, 0.0], -0.2), ([0.0, 0.0], 0.3)]


def _equilibrium(tensions, force):
    chain = CATHETER.discretize(60)
    return chain.solve_statics(tensions, [PointLoad(CATHETER.length, [force, 0.0, 0.0])])


def _distance_to_polyline(points, polyline):
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    t = np.clip(np.sum((points[:, None] - a) * ab, axis=2) / np.sum(ab * ab, axis=1), 0.0, 1.0)
    return np.min(np.linalg.norm(points[:, None] - (a + t[..., None] * ab), axis=2), axis=1)


@pytest.mark.parametrize("seed", range(2))
@pytest.mark.parametrize("case", range(len(CASES)))
def test_centerline_within_2_pixels_of_the_projection(case, seed):
    eq = _equilibrium(*CASES[case])
    true = eq.positions(DENSE)
    rng = np.random.default_rng(seed)
    image = render_catheter_image(
        true, FRAME, SHAPE, CATHETER.outer_diameter, blur=1.5 + seed, noise_std=0.05, rng=rng
    )
    shape = extract_centerline(image, FRAME, SAMPLES, catheter_length=CATHETER.length)
    distance = _distance_to_polyline(shape.pixels, FRAME.to_image(true))
    assert distance.max() < 2.0, f"case {case}, seed {seed}: {distance.max():.2f} pixels"
    # At the same arc lengths (the skeleton's length rescaled to the catheter's): 3 pixels,
    # the 2 across plus 1 of arc-length slip along the curve.
    along = np.linalg.norm(shape.positions - eq.positions(SAMPLES), axis=1) / FRAME.pixel_size
    assert along.max() < 3.0, f"case {case}, seed {seed}: {along.max():.2f} pixels"
    assert np.all(shape.positions[:, 1] == 0.0)
    np.testing.assert_allclose(shape.position_std, 1.5e-4)


def test_frame_round_trip_and_convention():
    # +z of the base runs up the image (rows decrease), +x to the right (columns increase).
    points = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.5e-3], [1.5e-3, 0.0, 0.0]])
    pixels = FRAME.to_image(points)
    np.testing.assert_allclose(pixels, [[299.0, 150.0], [289.0, 150.0], [299.0, 160.0]])
    np.testing.assert_allclose(FRAME.to_base(pixels), points, atol=1e-15)


def test_observer_estimates_the_planar_tip_force_from_a_camera_image():
    observer = ContactObserver(CATHETER, max_contacts=1, contact_locations=[CATHETER.length])
    errors = []
    for seed, force in enumerate((0.1, 0.2, -0.15)):
        tensions = [0.8, 0.0]
        eq = _equilibrium(tensions, force)
        image = render_catheter_image(
            eq.positions(DENSE),
            FRAME,
            SHAPE,
            CATHETER.outer_diameter,
            noise_std=0.05,
            rng=np.random.default_rng(seed),
        )
        shape = extract_centerline(image, FRAME, SAMPLES, catheter_length=CATHETER.length)
        observer.reset()
        estimate = observer.estimate(tensions, shape.to_measurement())
        assert estimate.status is EstimateStatus.OK, estimate.message
        estimated = estimate.contacts[0].force if estimate.contacts else np.zeros(3)
        errors.append(estimated[0] - force)
    errors = np.abs(errors)
    # Stated bound: 20 mN on forces of 0.1-0.2 N (within Yaftian's 0.1-0.3 N window), with a
    # centreline of 1-pixel (0.15 mm) accuracy; measured errors are printed on failure.
    assert errors.max() < 0.02, f"lateral tip force errors {errors * 1e3} mN"


def test_bad_images_give_clear_errors():
    with pytest.raises(InputError, match="expected a 2D grayscale array"):
        extract_centerline(np.zeros((4, 4, 3)), FRAME, SAMPLES)
    with pytest.raises(InputError, match="the image is empty"):
        extract_centerline(np.zeros((0, 5)), FRAME, SAMPLES)
    with pytest.raises(InputError, match="image: entries must be finite"):
        extract_centerline(np.full((5, 5), np.nan), FRAME, SAMPLES)
    with pytest.raises(InputError, match="no catheter found"):
        extract_centerline(np.ones(SHAPE), FRAME, SAMPLES)
    # A dark blob far from the base pixel is not the catheter.
    image = np.ones(SHAPE)
    image[20:40, 20:40] = 0.0
    with pytest.raises(InputError, match="no catheter found at the base pixel"):
        extract_centerline(image, FRAME, SAMPLES)
    eq = _equilibrium([1.0, 0.0], 0.0)
    good = render_catheter_image(eq.positions(DENSE), FRAME, SHAPE, CATHETER.outer_diameter)
    with pytest.raises(InputError, match="arc_lengths: the visible centreline"):
        extract_centerline(good, FRAME, [0.01, 0.05])
    with pytest.raises(InputError, match="arc_lengths: expected increasing"):
        extract_centerline(good, FRAME, [0.02, 0.01])
    with pytest.raises(InputError, match="pixel_size"):
        ImageFrame(pixel_size=0.0, base_pixel=(0.0, 0.0))
    with pytest.raises(InputError, match="orthogonal unit vectors"):
        ImageFrame(pixel_size=1e-4, base_pixel=(0.0, 0.0), x_direction=(1.0, 0.0))
