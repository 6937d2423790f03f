"""The chain's flags must be bools: ``torsion="no"`` is truthy and was taken as True."""

from __future__ import annotations

import numpy as np
import pytest

from models import ParameterError, PRBChain, presets


@pytest.mark.parametrize("torsion", ["no", "False", 1, None, [False]])
def test_discretize_torsion_must_be_a_bool(torsion):
    with pytest.raises(ParameterError, match="^torsion: expected True or False"):
        presets.yaftian().discretize(10, torsion=torsion)


@pytest.mark.parametrize("torsion", ["no", 0])
def test_chain_torsion_must_be_a_bool(torsion):
    with pytest.raises(ParameterError, match="^torsion: expected True or False"):
        PRBChain(presets.yaftian(), n_links=10, torsion=torsion)


@pytest.mark.parametrize(("torsion", "dof"), [(False, 2), (np.bool_(False), 2), (True, 3)])
def test_chain_torsion_bools_pass(torsion, dof):
    assert PRBChain(presets.yaftian(), n_links=10, torsion=torsion).dof_per_joint == dof
