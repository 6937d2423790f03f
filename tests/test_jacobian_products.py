"""The measurement Jacobians' products without the Jacobians (observer.jacobian_products).

The explicit Jacobians (:meth:`models.Configuration.position_jacobians`,
:meth:`models.Configuration.curvature_jacobians`) are checked against finite differences in
``test_derivatives``; here the prefix-sum products must equal them times a matrix, to rounding
(1e-12 of the product's scale: a few hundred products summed in another order), at seeded
random bent configurations, with and without torsion.
"""

from __future__ import annotations

import numpy as np
import pytest

from models import Configuration, presets
from observer.jacobian_products import curvature_jacobian_products, point_jacobian_products
from observer.measurement import MeasurementModel, ShapeMeasurement


def _bent(torsion: bool, n_links: int, seed: int):
    chain = presets.yaftian().discretize(n_links, torsion=torsion)
    rng = np.random.default_rng(seed)
    return chain, Configuration(chain, rng.normal(scale=0.1, size=chain.nv)), rng


@pytest.mark.parametrize("torsion", [True, False])
def test_point_and_curvature_products_are_the_jacobians_times_x(torsion):
    chain, configuration, rng = _bent(torsion, 40, 41)
    length = chain.catheter.length
    s = np.concatenate([[0.0, 0.5 * chain.joint_arc_lengths[0]], chain.joint_arc_lengths, [length]])
    X = rng.normal(size=(chain.nv, 5))
    expected = np.einsum("nij,jk->nik", configuration.position_jacobians(s), X)
    found = point_jacobian_products(chain, configuration, s, X)
    np.testing.assert_allclose(found, expected, rtol=0, atol=1e-12 * np.max(np.abs(expected)))
    s_fbg = np.linspace(0.0, length, 17)
    expected = np.einsum("nij,jk->nik", configuration.curvature_jacobians(s_fbg), X)
    found = curvature_jacobian_products(chain, configuration, s_fbg, X)
    np.testing.assert_allclose(found, expected, rtol=0, atol=1e-12 * np.max(np.abs(expected)))


@pytest.mark.parametrize("torsion", [True, False])
def test_measurement_product_is_its_jacobian_times_x(torsion):
    # Every kind of sensor at once, with one unobserved component (infinite std) dropped.
    chain, configuration, rng = _bent(torsion, 30, 42)
    length = chain.catheter.length
    s = np.linspace(length / 16, length, 16)
    position_std = np.full((16, 3), 1e-4)
    position_std[3, 2] = np.inf
    shape = ShapeMeasurement(
        arc_lengths=s,
        positions=np.zeros((16, 3)),
        position_std=position_std,
        curvature_arc_lengths=np.linspace(length / 20, length - length / 20, 10),
        curvatures=np.zeros((10, 2)),
        curvature_std=0.05,
        tip_position=np.zeros(3),
        tip_rotation=np.eye(3),
        tip_position_std=1e-4,
        tip_rotation_std=0.01,
    )
    model = MeasurementModel(chain, shape)
    X = rng.normal(size=(chain.nv, 4))
    values, C = model.predict(configuration)
    expected = C @ X
    found = model.jacobian_product(configuration, X)
    assert found.shape == (model.size, 4)
    np.testing.assert_allclose(found, expected, rtol=0, atol=1e-12 * np.max(np.abs(expected)))
    np.testing.assert_array_equal(model.values(configuration), values)
