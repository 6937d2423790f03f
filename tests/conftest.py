"""Shared fixtures of the test suite."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from models import Catheter, Section, Tendon


@pytest.fixture
def two_section_catheter() -> Catheter:
    """A 3D test catheter: stiff shaft and soft tip, tendons anchored at different places."""
    ei_shaft, ei_tip = 2.0e-3, 7.0e-4
    return Catheter(
        name="two_section",
        length=0.06,
        outer_diameter=3e-3,
        sections=[Section(0.025, ei_shaft, ei_shaft / 1.3), Section(0.035, ei_tip, ei_tip / 1.3)],
        tendons=[
            Tendon(offset=1.2e-3, angle=0.3),
            Tendon(offset=1.2e-3, angle=2.2, anchor=0.045),
        ],
    )


@pytest.fixture(params=[True, False], ids=["torsion", "no_torsion"])
def frictional_chain(request, two_section_catheter):
    """The two-section catheter's 12-link chain, with and without torsion.

    Its tendons have channel friction (0.2 and 0.1) and the second one is helical: every
    term of the statics.
    """
    catheter = replace(
        two_section_catheter,
        tendons=(
            Tendon(1.2e-3, 0.3, friction_coefficient=0.2),
            Tendon(1.2e-3, 2.2, anchor=0.045, friction_coefficient=0.1, helix_pitch=0.03),
        ),
    )
    return catheter.discretize(12, torsion=request.param)


@pytest.fixture
def rng() -> np.random.Generator:
    """Seeded generator: every random test is reproducible."""
    return np.random.default_rng(20261214)
