r"""Catheter shape from a 2D camera image (Yaftian's shape input), and a synthetic renderer.

Pipeline of :func:`extract_centerline`: threshold the grayscale image (Otsu), keep the
connected region at the base, skeletonize it, walk the skeleton graph from the base to the
pixel farthest along it (the longest path: spurs of the skeleton are shorter), smooth the pixel
path, and resample it at the requested arc lengths in the base frame (Yaftian, thesis, Ch. 2:
the centreline of the catheter in an image, fitted and fed to the force estimator).

Image-to-base convention (:class:`ImageFrame`). Pixels are indexed ``(row, column)``, rows
downward. The camera looks along the base frame's y axis at the catheter's bending plane, the
x-z plane of the base frame (the plane of Yaftian's two antipodal tendons at angles 0 and pi).
A pixel ``p`` maps to

.. math::

    x = a\, (p - p_0) \cdot e_x, \qquad y = 0, \qquad z = a\, (p - p_0) \cdot e_z,

with :math:`a` the pixel size [m/pixel], :math:`p_0` the base pixel (the origin), and
:math:`e_x, e_z` the unit image directions, in (row, column) components, of the base x and z
axes. The default has the catheter entering from the bottom edge and pointing up the image
(:math:`e_z = (-1, 0)`), with +x to the right (:math:`e_x = (0, 1)`).

scikit-image is an optional dependency (the ``vision`` extra), imported on first use.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import brief, float_array, number, numbers
from .exceptions import InputError, MissingDependencyError
from .measurement import ShapeMeasurement

__all__ = [
    "CameraShape",
    "ImageFrame",
    "extract_centerline",
    "render_catheter_image",
]

#: Width of the Gaussian smoothing of the skeleton's pixel path [pixels]: the skeleton steps
#: by whole pixels in 8 directions, so its chord length overestimates the arc length by up to
#: 8 % on a staircase; 3 pixels removes the staircase and bends the path by < 0.1 pixel on a
#: catheter bent to a radius of 100 pixels or more.
_SMOOTHING_PIXELS = 3.0


def _skimage():  # noqa: ANN202
    try:
        import skimage.filters
        import skimage.measure
        import skimage.morphology
    except ImportError as error:
        raise MissingDependencyError(
            'camera images need scikit-image: pip install "catheter-observer[vision]"'
        ) from error
    return skimage


@dataclass(frozen=True)
class ImageFrame:
    """Calibration of the camera: pixel size and the image-to-base-frame transform.

    Attributes:
        pixel_size: Size of one pixel in the catheter's plane [m/pixel], > 0.
        base_pixel: Image position of the catheter base (the origin), ``(row, column)``
            [pixels]; usually on an image edge, where the clamp is.
        z_direction: Unit image direction ``(d_row, d_column)`` of the base +z axis.
        x_direction: Unit image direction of the base +x axis, orthogonal to ``z_direction``.
    """

    pixel_size: float
    base_pixel: tuple[float, float]
    z_direction: tuple[float, float] = (-1.0, 0.0)
    x_direction: tuple[float, float] = (0.0, 1.0)

    def __post_init__(self) -> None:
        number(self.pixel_size, "pixel_size", low=0.0, low_open=True, unit="m/pixel")
        float_array(self.base_pixel, "base_pixel", [2])
        z = float_array(self.z_direction, "z_direction", [2])
        x = float_array(self.x_direction, "x_direction", [2])
        # Unit and orthogonal to 1e-9: directions are typed or computed in double precision.
        if abs(z @ z - 1.0) > 1e-9 or abs(x @ x - 1.0) > 1e-9 or abs(x @ z) > 1e-9:
            raise InputError(
                f"z_direction, x_direction: expected orthogonal unit vectors, got {z} and {x}"
            )

    def to_base(self, pixels: np.ndarray) -> np.ndarray:
        """Map image points ``(row, column)`` (K, 2) [pixels] to base-frame points (K, 3) [m]."""
        offset = np.asarray(pixels, dtype=float) - np.asarray(self.base_pixel, dtype=float)
        x = offset @ np.asarray(self.x_direction, dtype=float)
        z = offset @ np.asarray(self.z_direction, dtype=float)
        return self.pixel_size * np.stack([x, np.zeros_like(x), z], axis=1)

    def to_image(self, position_in_base: np.ndarray) -> np.ndarray:
        """Project base-frame points (K, 3) [m] to image points ``(row, column)`` [pixels]."""
        points = np.asarray(position_in_base, dtype=float) / self.pixel_size
        return (
            np.asarray(self.base_pixel, dtype=float)
            + points[:, :1] * np.asarray(self.x_direction, dtype=float)
            + points[:, 2:3] * np.asarray(self.z_direction, dtype=float)
        )


@dataclass(frozen=True, eq=False)
class CameraShape:
    """The catheter's centreline measured in one image, resampled at requested arc lengths.

    Attributes:
        arc_lengths: Arc lengths of the samples, (N,) [m].
        positions: Their positions in the base frame, (N, 3) [m]; y (out of the image plane)
            is 0.
        position_std: Noise per coordinate, (3,) [m]: in-plane from the pixel accuracy times
            the pixel size; out of plane as given (``np.inf`` if the catheter may leave the
            plane).
        pixels: The ordered centreline in the image from the base, (K, 2) ``(row, column)``
            [pixels] (smoothed skeleton path).
        measured_length: Length of the visible centreline before any rescaling [m].
    """

    arc_lengths: np.ndarray
    positions: np.ndarray
    position_std: np.ndarray
    pixels: np.ndarray
    measured_length: float

    def to_measurement(self) -> ShapeMeasurement:
        """The samples as an observer :class:`ShapeMeasurement`."""
        return ShapeMeasurement(
            arc_lengths=self.arc_lengths, positions=self.positions, position_std=self.position_std
        )


def _check_image(image: object) -> np.ndarray:
    array = numbers(image, "image")
    if array.ndim != 2:
        raise InputError(f"image: expected a 2D grayscale array, got shape {array.shape}")
    if array.size == 0:
        raise InputError(f"image: the image is empty, shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InputError("image: entries must be finite (no NaN or inf)")
    return array


def extract_centerline(  # noqa: PLR0913
    image: np.ndarray,
    frame: ImageFrame,
    arc_lengths: np.ndarray,
    *,
    catheter_length: float | None = None,
    dark_catheter: bool = True,
    pixel_std: float = 1.0,
    out_of_plane_std: float | None = None,
) -> CameraShape:
    """Extract the catheter's centreline from a grayscale image, in the base frame.

    Args:
        image: Grayscale image, (H, W), any numeric range.
        frame: Camera calibration; its base pixel selects the catheter's region and starts the
            path.
        arc_lengths: Arc lengths to sample, increasing, within the visible length [m].
        catheter_length: If given, the visible centreline (base to tip, the whole catheter in
            view) is rescaled to this length [m], which removes the skeleton's few-percent
            length error at its ends. ``None``: arc lengths as measured.
        dark_catheter: The catheter is darker than the background (else brighter).
        pixel_std: Accuracy of the centreline [pixels] (about 1 pixel on blurred, noisy images).
        out_of_plane_std: Noise given to the out-of-plane coordinate y = 0 [m]; default the
            in-plane value (a planar catheter); ``np.inf`` when it may leave the plane.

    Returns:
        The centreline samples and their noise, ready for :class:`ShapeMeasurement`.

    Raises:
        InputError: On a non-2D, empty or non-finite image, bad arc lengths, or if no
            catheter is found at the base pixel.
        MissingDependencyError: Without scikit-image.
    """
    skimage = _skimage()
    pixels = _check_image(image)
    if not isinstance(frame, ImageFrame):
        raise InputError(f"frame: expected an ImageFrame, got {brief(frame)}")
    s = float_array(arc_lengths, "arc_lengths", [None])
    if s.size == 0 or np.any(np.diff(s) <= 0.0) or s[0] < 0.0:
        raise InputError(f"arc_lengths: expected increasing values >= 0 m, got {brief(s)}")
    std = number(pixel_std, "pixel_std", low=0.0, low_open=True, unit="pixels")
    mask = _catheter_mask(skimage, pixels, frame, dark_catheter)
    path = _skeleton_path(skimage, mask, frame)
    path = _smoothed(path)
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(steps)]) * frame.pixel_size
    measured = float(along[-1])
    if catheter_length is not None:
        length = number(catheter_length, "catheter_length", low=0.0, low_open=True, unit="m")
        along *= length / measured
    if s[-1] > along[-1] * (1.0 + 1e-9):
        raise InputError(
            f"arc_lengths: the visible centreline is {along[-1]:.6g} m long, asked for "
            f"{s[-1]:.6g} m"
        )
    base_path = frame.to_base(path)
    positions = np.stack([np.interp(s, along, base_path[:, k]) for k in range(3)], axis=1)
    in_plane = std * frame.pixel_size
    out = in_plane if out_of_plane_std is None else float(out_of_plane_std)
    return CameraShape(
        arc_lengths=s,
        positions=positions,
        position_std=np.array([in_plane, out, in_plane]),
        pixels=path,
        measured_length=measured,
    )


def _catheter_mask(skimage, pixels: np.ndarray, frame: ImageFrame, dark: bool) -> np.ndarray:  # noqa: ANN001
    """Foreground by Otsu's threshold, the connected region nearest the base pixel."""
    if float(np.ptp(pixels)) == 0.0:
        raise InputError("image: no catheter found (the image is uniform)")
    threshold = skimage.filters.threshold_otsu(pixels)
    mask = pixels < threshold if dark else pixels > threshold
    labels = skimage.measure.label(mask, connectivity=2)
    if labels.max() == 0:
        raise InputError("image: no catheter found (nothing beyond the threshold)")
    rows, cols = np.nonzero(labels)
    base = np.asarray(frame.base_pixel, dtype=float)
    nearest = int(np.argmin((rows - base[0]) ** 2 + (cols - base[1]) ** 2))
    gap = float(np.hypot(rows[nearest] - base[0], cols[nearest] - base[1]))
    region = labels == labels[rows[nearest], cols[nearest]]
    # The region must reach the base within its own width (about sqrt(area / length) pixels).
    width = max(2.0, float(np.sqrt(region.sum())) / 4.0)
    if gap > width:
        raise InputError(
            f"image: no catheter found at the base pixel {tuple(base)} (the nearest "
            f"foreground is {gap:.1f} pixels away)"
        )
    return region


def _skeleton_path(skimage, mask: np.ndarray, frame: ImageFrame) -> np.ndarray:  # noqa: ANN001
    """Ordered skeleton pixels from the base to the farthest skeleton pixel, (K, 2)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    # Extend the image beyond its borders by repetition, so that a catheter leaving the
    # image through an edge (at its base) keeps a straight skeleton through it instead of the
    # fork that skeletonize draws at a cut end.
    borders = (mask[0], mask[-1], mask[:, 0], mask[:, -1])
    pad = max(4, *(int(np.count_nonzero(border)) for border in borders)) + 2
    from scipy.ndimage import distance_transform_edt

    padded = np.pad(mask, pad, mode="edge")
    skeleton = skimage.morphology.skeletonize(padded)[pad:-pad, pad:-pad]
    clearance = distance_transform_edt(padded)[pad:-pad, pad:-pad]
    rows, cols = np.nonzero(skeleton)
    if len(rows) < 2:
        raise InputError("image: no catheter found (its skeleton has fewer than 2 pixels)")
    index = -np.ones(skeleton.shape, dtype=int)
    index[rows, cols] = np.arange(len(rows))
    sources, targets, weights = [], [], []
    height, width = skeleton.shape
    for dr, dc in ((0, 1), (1, -1), (1, 0), (1, 1)):
        r2, c2 = rows + dr, cols + dc
        inside = (r2 >= 0) & (r2 < height) & (c2 >= 0) & (c2 < width)
        neighbour = np.full(len(rows), -1)
        neighbour[inside] = index[r2[inside], c2[inside]]
        linked = neighbour >= 0
        sources.append(np.nonzero(linked)[0])
        targets.append(neighbour[linked])
        weights.append(np.full(int(linked.sum()), np.hypot(dr, dc)))
    graph = coo_matrix(
        (np.concatenate(weights), (np.concatenate(sources), np.concatenate(targets))),
        shape=(len(rows), len(rows)),
    ).tocsr()
    base = np.asarray(frame.base_pixel, dtype=float)
    start = int(np.argmin((rows - base[0]) ** 2 + (cols - base[1]) ** 2))
    distance, predecessors = dijkstra(
        graph, directed=False, indices=start, return_predecessors=True
    )
    end = int(np.argmax(np.where(np.isfinite(distance), distance, -1.0)))
    order = [end]
    while order[-1] != start:
        order.append(int(predecessors[order[-1]]))
    order = order[::-1]
    # The skeleton of a round end runs on from the end's centre toward its rim; the centreline
    # ends where the clearance to the boundary drops a pixel below the catheter's radius.
    radius = float(np.median(clearance[rows[order], cols[order]]))
    while len(order) > 2 and clearance[rows[order[-1]], cols[order[-1]]] < radius - 1.0:
        order.pop()
    path = np.stack([rows[order], cols[order]], axis=1).astype(float)
    # From the base pixel itself to the skeleton (the clamp is straight).
    if np.hypot(*(path[0] - base)) > 0.5:
        path = np.vstack([base, path])
    return path


def _smoothed(path: np.ndarray) -> np.ndarray:
    """Gaussian smoothing of the pixel path with fixed ends (see :data:`_SMOOTHING_PIXELS`)."""
    from scipy.ndimage import gaussian_filter1d

    if len(path) < 4:
        return path
    smooth = gaussian_filter1d(path, _SMOOTHING_PIXELS, axis=0, mode="nearest")
    smooth[0], smooth[-1] = path[0], path[-1]
    return smooth


def render_catheter_image(  # noqa: PLR0913
    position_in_base: np.ndarray,
    frame: ImageFrame,
    image_shape: tuple[int, int],
    diameter: float,
    *,
    blur: float = 1.5,
    noise_std: float = 0.02,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Draw a catheter's projection: a dark thick line on a bright background (for tests).

    The catheter is every pixel within half the ``diameter`` of the projected centreline
    (round ends), anti-aliased over one pixel, then blurred and given Gaussian noise.
    Intensities: background 0.8, catheter 0.2.

    Args:
        position_in_base: Centreline points from the base to the tip, (N, 3) [m]; y ignored.
        frame: Camera calibration.
        image_shape: ``(height, width)`` [pixels].
        diameter: Catheter diameter [m].
        blur: Standard deviation of the Gaussian blur [pixels], >= 0.
        noise_std: Standard deviation of the additive noise [-] (contrast is 0.6).
        rng: Random generator for the noise (default: seeded 0).

    Returns:
        The image, (height, width), floats.
    """
    from scipy.ndimage import gaussian_filter
    from scipy.spatial import cKDTree

    points = frame.to_image(float_array(position_in_base, "position_in_base", [None, 3]))
    height, width = (int(n) for n in image_shape)
    radius = 0.5 * number(diameter, "diameter", low=0.0, low_open=True, unit="m")
    radius /= frame.pixel_size
    # The centreline sampled every 0.1 pixel: the distance to the nearest sample is the
    # distance to the curve within 0.01 pixel, far below the one-pixel anti-aliasing.
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(steps)])
    fine = np.linspace(0.0, along[-1], max(2, int(np.ceil(along[-1] / 0.1)) + 1))
    samples = np.stack([np.interp(fine, along, points[:, k]) for k in range(2)], axis=1)
    rows, cols = np.mgrid[0:height, 0:width]
    grid = np.stack([rows.ravel(), cols.ravel()], axis=1).astype(float)
    distance = cKDTree(samples).query(grid)[0].reshape(height, width)
    coverage = np.clip(radius + 0.5 - distance, 0.0, 1.0)
    image = 0.8 - 0.6 * coverage
    if blur > 0.0:
        image = gaussian_filter(image, blur, mode="nearest")
    generator = rng if rng is not None else np.random.default_rng(0)
    return image + generator.normal(scale=noise_std, size=image.shape)
