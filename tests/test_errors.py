"""Bad inputs raise a clear ParameterError (one test each)."""

from __future__ import annotations

import numpy as np
import pytest

from models import Catheter, ParameterError, PointLoad, Section, Tendon, presets


@pytest.fixture(scope="module")
def chain():
    return presets.yaftian().discretize(20)


def make(**overrides):
    base = dict(
        length=0.04,
        outer_diameter=3e-3,
        sections=[Section(0.04, 7e-4, 5e-4)],
        tendons=[Tendon(1.5e-3, 0.0)],
    )
    base.update(overrides)
    return Catheter(**base)


def test_negative_tension(chain):
    with pytest.raises(ParameterError, match="tensions: must be >= 0"):
        chain.solve_statics([-0.1, 0.0])


def test_nan_tension(chain):
    with pytest.raises(ParameterError, match="tensions: entries must be finite"):
        chain.solve_statics([np.nan, 0.0])


def test_wrong_number_of_tensions(chain):
    with pytest.raises(ParameterError, match="expected 2 values"):
        chain.solve_statics([0.1])


def test_arc_length_beyond_tip(chain):
    with pytest.raises(ParameterError, match=r"must lie in \[0, 0.04\]"):
        chain.solve_statics([0, 0], loads=[PointLoad(0.05, force=[0.1, 0, 0])])


def test_negative_arc_length():
    with pytest.raises(ParameterError, match="arc_length: must be >= 0"):
        PointLoad(-0.01, force=[0.1, 0, 0])


def test_query_outside_catheter(chain):
    eq = chain.solve_statics([0.1, 0.0])
    with pytest.raises(ParameterError, match="arc_lengths: must lie in"):
        eq.positions([0.01, 0.041])


def test_wrong_force_shape():
    with pytest.raises(ParameterError, match=r"force: expected shape \(3\)"):
        PointLoad(0.02, force=[0.1, 0.0])


def test_non_numeric_force():
    # The error names the field (it once raised a TypeError from inside the check).
    with pytest.raises(ParameterError, match="force: expected a numeric array"):
        PointLoad(0.01, ["a", "b", "c"])


def test_wrong_q0_shape(chain):
    with pytest.raises(ParameterError, match="q0: expected shape"):
        chain.solve_statics([0, 0], q0=np.zeros(3))


@pytest.mark.parametrize("field", ["bending_stiffness", "torsional_stiffness", "length"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_nonpositive_section_values(field, value):
    args = dict(length=0.04, bending_stiffness=7e-4, torsional_stiffness=5e-4)
    args[field] = value
    with pytest.raises(ParameterError, match=rf"sections\[0\].{field}: must be > 0"):
        make(sections=[Section(**args)])


def test_nonpositive_length():
    with pytest.raises(ParameterError, match="length: must be > 0"):
        make(length=0.0)


def test_sections_do_not_add_up():
    with pytest.raises(ParameterError, match="lengths add up to 0.03 m"):
        make(sections=[Section(0.03, 7e-4, 5e-4)])


def test_tendon_anchored_beyond_tip():
    with pytest.raises(ParameterError, match=r"tendons\[0\].anchor: must be within"):
        make(tendons=[Tendon(1.5e-3, 0.0, anchor=0.05)])


def test_tendon_outside_catheter():
    with pytest.raises(ParameterError, match=r"tendons\[0\].offset: must be within"):
        make(tendons=[Tendon(2e-3, 0.0)])


def test_too_few_links():
    cat = make(
        sections=[Section(0.02, 7e-4, 5e-4), Section(0.02, 7e-4, 5e-4)],
        tendons=[Tendon(1e-3, 0.0, anchor=0.03)],
    )
    with pytest.raises(ParameterError, match="need at least 3 links"):
        cat.discretize(2)


def test_yaml_round_trip(tmp_path):
    for make_preset in presets.PRESETS.values():
        cat = make_preset()
        cat.to_yaml(tmp_path / "c.yaml")
        assert Catheter.from_yaml(tmp_path / "c.yaml") == cat


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("length: [0.04\n", "not valid YAML"),
        ("- 1\n- 2\n", "expected a mapping at the top level"),
        ("length: 0.04\nouter_diameter: 0.003\n", "missing field.*sections"),
        (
            "length: 0.04\nouter_diameter: 0.003\nsections:\n"
            "- {length: 0.04, bending_stiffness: 1}\n",
            r"sections\[0\]: missing field.*torsional_stiffness",
        ),
        (
            "length: 0.04\nouter_diameter: 0.003\ncolour: red\nsections: []\n",
            "unknown field.*colour",
        ),
        (
            "length: 0.04\nouter_diameter: 0.003\nsections:\n"
            "- {length: 0.04, bending_stiffness: -1, torsional_stiffness: 1}\n",
            r"sections\[0\].bending_stiffness: must be > 0",
        ),
        (
            "length: 0.04\nouter_diameter: 0.003\nsections:\n"
            "- {length: 0.04, bending_stiffness: abc, torsional_stiffness: 1}\n",
            r"sections\[0\].bending_stiffness: expected a number",
        ),
        (
            "length: 0.04\nouter_diameter: 0.003\nsections: 3\n",
            "sections: expected a list",
        ),
    ],
)
def test_malformed_yaml(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ParameterError, match=message) as info:
        Catheter.from_yaml(path)
    assert str(path) in str(info.value), "the error names the file"


def test_missing_yaml_file(tmp_path):
    with pytest.raises(ParameterError, match="cannot read"):
        Catheter.from_yaml(tmp_path / "nope.yaml")


def test_unconverged_solve_raises():
    from models import ConvergenceError, StaticsSolver

    chain = presets.yaftian().discretize(10)
    solver = StaticsSolver(chain, max_iterations=1)
    with pytest.raises(ConvergenceError) as info:
        solver.solve([0, 0], loads=[PointLoad(0.04, force=[3.0, 0, 0])])
    assert info.value.iterations > 0 and info.value.residual > 0


def test_arc_length_cache_checks_content_not_identity(chain):
    # Validated arc lengths are cached by content: an array that passed once and is then
    # changed in place must be checked again, and the returned array cannot be written.
    eq = chain.solve_statics([0.1, 0.0])
    s = np.array([0.01, 0.02])
    checked = chain.check_arc_lengths(s)
    with pytest.raises(ValueError, match="read-only"):
        checked[0] = 0.5
    s[1] = 0.041
    with pytest.raises(ParameterError, match="arc_lengths: must lie in"):
        eq.positions(s)
    s[1] = np.nan
    with pytest.raises(ParameterError, match="finite"):
        eq.positions(s)


def test_point_force_problem_matches_and_validates(chain):
    from models import StaticsSolver

    solver = StaticsSolver(chain)
    s, force = np.array([0.025, 0.04]), np.array([[0.01, 0.0, -0.02], [0.0, 0.03, 0.0]])
    q = solver.solve([0.3, 0.0]).q
    loads = [PointLoad(a, f) for a, f in zip(s, force, strict=True)]
    expected = solver.residual(q, solver.problem([0.3, 0.0], loads), tangent=True)
    actual = solver.residual(q, solver.point_force_problem([0.3, 0.0], s, force), tangent=True)
    np.testing.assert_array_equal(actual[0], expected[0])
    np.testing.assert_array_equal(actual[1], expected[1])
    with pytest.raises(ParameterError, match="forces"):
        solver.point_force_problem([0.3, 0.0], s, force[:1])
    with pytest.raises(ParameterError, match="forces"):
        solver.point_force_problem([0.3, 0.0], s, np.full((2, 3), np.nan))
    with pytest.raises(ParameterError, match="arc_lengths"):
        solver.point_force_problem([0.3, 0.0], [0.02, 0.05], force)
