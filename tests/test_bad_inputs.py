"""Bad inputs raise the library's own errors, naming the field; good inputs still pass.

Each case was once a raw exception, a hang or a silent wrong value: a YAML file whose aliases
expand to gigabytes, numbers given as strings, truthy strings taken for True, observer settings
that made every frame fail.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from models import Catheter, ParameterError, PointLoad, Section, Tendon, presets
from observer import ContactObserver, InputError, ShapeMeasurement, Surface

#: Longest error message accepted [characters]: a message echoes a bad value, never all of it.
_MESSAGE_LIMIT = 1000

VALID_YAML = (
    "length: 0.04\n"
    "outer_diameter: 0.003\n"
    "sections:\n"
    "- {length: 0.04, bending_stiffness: 0.0007, torsional_stiffness: 0.0005}\n"
)


def billion_laughs() -> str:
    """Nine levels of nine aliases each: 9**9 strings once expanded, from under 500 bytes."""
    items = ["&a [" + ", ".join(['"lol"'] * 9) + "]"]
    for previous, current in zip("abcdefgh", "bcdefghi", strict=True):
        items.append(f"&{current} [" + ", ".join([f"*{previous}"] * 9) + "]")
    return (
        "length: [" + ", ".join(items) + "]\nouter_diameter: 0.003\n"
        "sections:\n- {length: 0.04, bending_stiffness: 7.0e-4, torsional_stiffness: 5.0e-4}\n"
    )


def load(tmp_path, content: str | bytes) -> Catheter:
    path = tmp_path / "catheter.yaml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return Catheter.from_yaml(path)


# ----------------------------------------------------------------------------- YAML loading
def test_yaml_billion_laughs_is_refused_with_a_short_message(tmp_path):
    text = billion_laughs()
    assert len(text.encode()) < 600, "the attack is a small file"
    with pytest.raises(ParameterError, match="anchors and aliases") as info:
        load(tmp_path, text)
    assert len(str(info.value)) < _MESSAGE_LIMIT


@pytest.mark.parametrize(
    "extra",
    [
        "name: &label cath\n",  # an anchor alone
        "tendons:\n- &t {offset: 1.0e-3}\n- *t\n",  # an anchor and its alias
    ],
)
def test_yaml_anchor_or_alias_is_refused(tmp_path, extra):
    with pytest.raises(ParameterError, match="anchors and aliases"):
        load(tmp_path, VALID_YAML + extra)


def test_yaml_file_over_the_size_limit_is_refused_before_parsing(tmp_path, monkeypatch):
    import yaml

    from models.catheter import MAX_YAML_BYTES

    def parse(*args, **kwargs):
        raise AssertionError("the file was parsed")

    monkeypatch.setattr(yaml, "load", parse)
    padding = "# " + "x" * 98 + "\n"
    text = VALID_YAML + padding * (MAX_YAML_BYTES // len(padding) + 1)
    with pytest.raises(ParameterError, match=f"larger than {MAX_YAML_BYTES} bytes"):
        load(tmp_path, text)


def test_yaml_file_just_under_the_size_limit_loads(tmp_path):
    from models.catheter import MAX_YAML_BYTES

    padding = "# " + "x" * 98 + "\n"
    text = VALID_YAML + padding * ((MAX_YAML_BYTES - len(VALID_YAML)) // len(padding))
    assert len(text) <= MAX_YAML_BYTES
    assert load(tmp_path, text).length == 0.04


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (VALID_YAML + "1: 2\n", "field names must be strings, got int 1"),
        (
            VALID_YAML.replace("- {length: 0.04,", "- {7: x, length: 0.04,"),
            r"sections\[0\]: field names must be strings, got int 7",
        ),
        (VALID_YAML + "? [1, 2]\n: 3\n", "not valid YAML"),
    ],
)
def test_yaml_non_string_keys(tmp_path, text, message):
    with pytest.raises(ParameterError, match=message):
        load(tmp_path, text)


def test_yaml_not_utf8(tmp_path):
    with pytest.raises(ParameterError, match=r"not UTF-8 text \(byte 0xff"):
        load(tmp_path, VALID_YAML.encode() + b"name: \xff\xfe\n")


@pytest.mark.parametrize("brackets", ["[]", "{a: }"])
def test_yaml_deep_nesting(tmp_path, brackets):
    depth = 100_000
    open_, close = brackets[0], brackets[-1]
    inner = "1" if open_ == "[" else "{a: 1}"
    with pytest.raises(ParameterError, match="nested deeper than"):
        load(tmp_path, open_ * depth + inner + close * depth)


@pytest.mark.parametrize("path", [None, 3, b"catheter.yaml", ["a.yaml"]])
def test_yaml_path_that_is_not_a_path(path):
    with pytest.raises(ParameterError, match="path: expected a file path"):
        Catheter.from_yaml(path)


@pytest.mark.parametrize("value", ["0", "''", "{}", "null", "abc", "{offset: 1.0e-3}"])
def test_yaml_tendons_that_are_not_a_list(tmp_path, value):
    with pytest.raises(ParameterError, match="tendons: expected a list"):
        load(tmp_path, VALID_YAML + f"tendons: {value}\n")


@pytest.mark.parametrize("tendons", ["tendons: []\n", ""])
def test_yaml_empty_or_absent_tendon_list_is_a_passive_catheter(tmp_path, tendons):
    assert load(tmp_path, VALID_YAML + tendons).tendons == ()


def test_yaml_tendon_less_preset_round_trip(tmp_path):
    khan = presets.khan()
    assert khan.tendons == ()
    khan.to_yaml(tmp_path / "khan.yaml")
    assert Catheter.from_yaml(tmp_path / "khan.yaml") == khan


def test_yaml_huge_value_is_not_echoed_in_full(tmp_path):
    text = VALID_YAML + "name: [" + ", ".join(["123456"] * 100_000) + "]\n"
    with pytest.raises(ParameterError, match="name: expected a string") as info:
        load(tmp_path, text)
    assert len(str(info.value)) < _MESSAGE_LIMIT


def test_yaml_quoted_number_is_refused_and_yaml12_float_is_read(tmp_path):
    quoted = VALID_YAML.replace("bending_stiffness: 0.0007", "bending_stiffness: '7e-4'")
    with pytest.raises(ParameterError, match=r"bending_stiffness: expected a number, got str"):
        load(tmp_path, quoted)
    plain = VALID_YAML.replace("bending_stiffness: 0.0007", "bending_stiffness: 7e-4")
    assert load(tmp_path, plain).sections[0].bending_stiffness == 7e-4


@pytest.mark.parametrize("field", ["name", "sections[0].name", "tendons[0].name"])
def test_names_must_be_strings(field):
    kwargs = dict(
        length=0.04,
        outer_diameter=3e-3,
        sections=[Section(0.04, 7e-4, 5e-4)],
        tendons=[Tendon(1e-3)],
    )
    if field == "name":
        kwargs["name"] = 12
    elif field.startswith("sections"):
        kwargs["sections"] = [Section(0.04, 7e-4, 5e-4, name=12)]
    else:
        kwargs["tendons"] = [Tendon(1e-3, name=12)]
    with pytest.raises(ParameterError, match="^" + re.escape(f"{field}: expected a string")):
        Catheter(**kwargs)


def test_huge_sections_value_is_not_echoed_in_full():
    with pytest.raises(ParameterError, match="sections: expected a list") as info:
        Catheter(length=0.04, outer_diameter=3e-3, sections="x" * 10_000_000)
    assert len(str(info.value)) < _MESSAGE_LIMIT


# ------------------------------------------------------------------ numbers must be numbers
@pytest.mark.parametrize(
    "force",
    [["0.5", 0, 0], [True, 0, 0], [0.5, False, 0], "0.5", [1j, 0, 0], [None, 0, 0], {"x": 1}],
)
def test_point_load_force_must_be_numbers(force):
    with pytest.raises(ParameterError, match="^force: expected a numeric array"):
        PointLoad(0.02, force=force)


@pytest.mark.parametrize(
    "force",
    [
        [0.5, 0, 0],
        (0.5, 0, 0),
        [1, 0, 0],
        np.array([0.5, 0.0, 0.0], dtype=np.float32),
        np.array([1, 0, 0], dtype=np.int64),
        [np.float64(0.5), np.int32(0), 0.0],
        np.array([[0.5], [0.0], [0.0]])[:, 0],
    ],
)
def test_point_load_force_legitimate_inputs_pass(force):
    load_ = PointLoad(np.float64(0.02), force=force)
    np.testing.assert_array_equal(load_.force, np.asarray(force, dtype=float))
    assert load_.force.dtype == np.float64


def test_tendon_field_given_as_string():
    with pytest.raises(ParameterError, match=r"tendons\[0\].angle: expected a number, got str"):
        Catheter(
            length=0.04,
            outer_diameter=3e-3,
            sections=[Section(0.04, 7e-4, 5e-4)],
            tendons=[Tendon(1e-3, angle="0")],
        )


def test_follower_must_be_a_bool():
    with pytest.raises(ParameterError, match="^follower: expected True or False"):
        PointLoad(0.02, force=[0.1, 0, 0], follower="no")
    assert PointLoad(0.02, follower=np.bool_(True)).follower is True


@pytest.fixture(scope="module")
def chain():
    return presets.yaftian().discretize(10)


@pytest.mark.parametrize("tensions", [["0.5", 0.0], [True, 0.0], "0.5 0"])
def test_statics_tensions_must_be_numbers(chain, tensions):
    with pytest.raises(ParameterError, match="^tensions: expected a numeric array"):
        chain.solve_statics(tensions)


@pytest.mark.parametrize("loads", [None, 5, "PointLoad", {"s": 0.02}])
def test_statics_loads_that_are_not_loads(chain, loads):
    with pytest.raises(ParameterError, match="^loads: expected a PointLoad"):
        chain.solve_statics([0.1, 0.0], loads=loads)


def test_statics_loads_sequences_pass(chain):
    load_ = PointLoad(0.04, force=[0.05, 0, 0])
    tips = [
        chain.solve_statics([0.1, 0.0], loads=loads).tip_position
        for loads in (load_, [load_], (load_,), (x for x in [load_]))
    ]
    for tip in tips[1:]:
        np.testing.assert_allclose(tip, tips[0], rtol=0, atol=1e-12)
    free = chain.solve_statics([0.1, 0.0], loads=()).tip_position
    assert np.linalg.norm(free - tips[0]) > 1e-4, "the load moves the tip"


# ------------------------------------------------------------------- ContactObserver settings
@pytest.fixture(scope="module")
def catheter():
    return presets.yaftian()


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("gravity", [np.nan, 0.0, 0.0], "entries must be finite"),
        ("gravity", "down", "expected a numeric array"),
        ("gravity", [0.0, -9.81], "expected shape"),
        ("friction_coefficient", "0.3", "expected a number"),
        ("friction_coefficient", None, "expected a number"),
        ("friction_coefficient", -0.1, "must be >= 0"),
        ("friction_coefficient", np.nan, "NaN"),
        ("friction_coefficient", True, "expected a number"),
        ("confidence", "0.99", "expected a number"),
        ("confidence", 1.0, r"must be in \(0.5, 1\)"),
        ("confidence", 0.5, r"must be in \(0.5, 1\)"),
        ("axial_memory", None, "expected a number"),
        ("axial_memory", -1.0, "must be >= 0 frames"),
        ("axial_memory", np.inf, "must be finite"),
        ("merge_distance", -1.0, "must be > 0 m"),
        ("merge_distance", 0.0, "must be > 0 m"),
        ("merge_distance", np.nan, "NaN"),
        ("merge_distance", "1e-3", "expected a number"),
        ("max_iterations", 0, "must be >= 1"),
        ("max_iterations", 2.5, "expected an integer"),
        ("max_iterations", True, "expected an integer"),
        ("max_condition", np.nan, "NaN"),
        ("max_condition", 0.5, "must be >= 1"),
        ("max_condition", "1e12", "expected a number"),
        ("contact_locations", [], "at least one arc length"),
        ("contact_locations", ["0.04"], "expected a numeric array"),
        ("contact_locations", [0.05], "must lie in"),
        ("torsion", "no", "expected True or False"),
        ("torsion", 1, "expected True or False"),
        ("torsion", None, "expected True or False"),
        ("axial_prior", "no", "expected True or False"),
        ("linearization_tolerance", "0.1", "expected a number"),
        ("linearization_tolerance", -1.0, "must be >= 0"),
        ("surfaces", None, "expected a list or tuple"),
        ("surfaces", Surface([0, 0, 0], [1, 0, 0]), "expected a list or tuple"),
        ("surfaces", [None], r"\[0\]: expected an observer.Surface"),
        ("max_contacts", -1, "expected an integer >= 0|must be >= 0"),
        ("max_contacts", True, "expected an integer"),
        ("refinement", None, "expected"),
    ],
)
def test_observer_settings(catheter, field, value, message):
    with pytest.raises(InputError, match=rf"^{field}.*{message}"):
        ContactObserver(catheter, n_links=10, **{field: value})


def test_observer_legitimate_settings_pass(catheter):
    observer = ContactObserver(
        catheter,
        n_links=np.int64(10),
        max_contacts=np.int64(1),
        friction_coefficient=np.float64(0.2),
        surfaces=[Surface((0, 0, 0), (0, 2, 0), friction_coefficient=0)],
        torsion=np.bool_(False),
        gravity=(0, 0, -9.81),
        confidence=np.float32(0.99),
        merge_distance=1,
        max_iterations=np.int32(12),
        max_condition=np.inf,
        contact_locations=np.array([catheter.length]),
        axial_memory=0,
    )
    assert observer.chain.torsion is False
    np.testing.assert_array_equal(observer.gravity, [0.0, 0.0, -9.81])
    assert observer.max_iterations == 12 and isinstance(observer.max_iterations, int)
    assert observer.max_condition == np.inf
    assert observer.merge_distance == 1.0
    np.testing.assert_array_equal(observer.surfaces[0].normal, [0.0, 1.0, 0.0])


@pytest.fixture(scope="module")
def observer(catheter):
    return ContactObserver(catheter, n_links=10, max_contacts=1)


def shape():
    s = np.linspace(0.005, 0.04, 8)
    return ShapeMeasurement(
        arc_lengths=s, positions=np.column_stack([0 * s, 0 * s, s]), position_std=1e-4
    )


@pytest.mark.parametrize(
    ("tension_std", "message"),
    [
        ([1e-3, 1e-3, 1e-3], r"expected a scalar or 2 values .* got shape \(3,\)"),
        ([1e-3], r"expected a scalar or 2 values .* got shape \(1,\)"),
        ([[1e-3, 1e-3]], r"expected a scalar or 2 values .* got shape \(1, 2\)"),
        ("0.01", "expected a numeric array"),
        (np.nan, "must be finite and > 0"),
    ],
)
def test_tension_std_of_the_wrong_kind(observer, tension_std, message):
    with pytest.raises(InputError, match=f"^tension_std: {message}"):
        observer.estimate([0.1, 0.0], shape(), tension_std=tension_std)


def test_tensions_given_as_strings(observer):
    with pytest.raises(InputError, match="^tensions: expected a numeric array"):
        observer.estimate(["0.1", "0"], shape())


def test_tension_std_per_tendon_passes(observer):
    estimate = observer.estimate([0.1, 0.0], shape(), tension_std=np.array([1e-3, 2e-3]))
    assert estimate.tensions.shape == (2,)


# ---------------------------------------------------------------------------------- Surface
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(friction_coefficient=-5), "^Surface.friction_coefficient: must be >= 0"),
        (dict(friction_coefficient=np.nan), "^Surface.friction_coefficient: .*NaN"),
        (dict(friction_coefficient="0.3"), "^Surface.friction_coefficient: expected a number"),
        (dict(friction_coefficient=True), "^Surface.friction_coefficient: expected a number"),
        (dict(normal=[np.nan, 0, 0]), "^Surface.normal: entries must be finite"),
        (dict(normal=[0, 0, 0]), "^Surface.normal: must be a nonzero vector"),
        (dict(normal=[1e-300, 0, 0]), "^Surface.normal: must be a nonzero vector"),
        (dict(normal=[1, 0]), "^Surface.normal: expected shape"),
        (dict(point="origin"), "^Surface.point: expected a numeric array"),
        (dict(capture_distance=-1e-3), "^Surface.capture_distance: must be > 0 m"),
        (dict(capture_distance=np.nan), "^Surface.capture_distance: .*NaN"),
    ],
)
def test_surface_bad_inputs(kwargs, message):
    args = dict(point=[0.0, 0.0, 0.0], normal=[1.0, 0.0, 0.0]) | kwargs
    with pytest.raises(InputError, match=message):
        Surface(**args)


def test_surface_arrays_are_read_only_copies():
    normal = np.array([0.0, 0.0, 3.0])
    surface = Surface(np.zeros(3), normal, friction_coefficient=np.float64(0.4))
    normal[:] = np.nan
    np.testing.assert_array_equal(surface.normal, [0.0, 0.0, 1.0])
    assert surface.friction_coefficient == 0.4
    with pytest.raises(ValueError, match="read-only"):
        surface.point[0] = 1.0


# ------------------------------------------------------------------------- ShapeMeasurement
def full_measurement(arrays):
    return ShapeMeasurement(
        arc_lengths=arrays["arc_lengths"],
        positions=arrays["positions"],
        position_std=arrays["position_std"],
        curvature_arc_lengths=arrays["curvature_arc_lengths"],
        curvatures=arrays["curvatures"],
        curvature_std=arrays["curvature_std"],
        tip_position=arrays["tip_position"],
        tip_rotation=arrays["tip_rotation"],
        tip_position_std=arrays["tip_position_std"],
        tip_rotation_std=arrays["tip_rotation_std"],
    )


def measurement_arrays():
    s = np.array([0.01, 0.02, 0.04])
    return dict(
        arc_lengths=s,
        positions=np.column_stack([0 * s, 0 * s, s]),
        position_std=np.full((3, 3), 1e-4),
        curvature_arc_lengths=np.array([0.01, 0.03]),
        curvatures=np.zeros((2, 2)),
        curvature_std=np.array([0.05, 0.05]),
        tip_position=np.array([0.0, 0.0, 0.04]),
        tip_rotation=np.eye(3),
        tip_position_std=np.array([1e-4, 1e-4, 1e-4]),
        tip_rotation_std=np.array([1e-2, 1e-2, 1e-2]),
    )


def test_measurement_ignores_later_changes_of_the_callers_arrays():
    arrays = measurement_arrays()
    measurement = full_measurement(arrays)
    before = {name: np.array(getattr(measurement, name)) for name in arrays}
    for value in arrays.values():
        value[...] = np.nan
    for name, expected in before.items():
        np.testing.assert_array_equal(getattr(measurement, name), expected, err_msg=name)


@pytest.mark.parametrize("name", sorted(measurement_arrays()))
def test_measurement_arrays_are_read_only(name):
    measurement = full_measurement(measurement_arrays())
    with pytest.raises(ValueError, match="read-only"):
        getattr(measurement, name).flat[0] = 1.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(positions=[["0", 0, 0.01], [0, 0, 0.02]]), "^positions: expected a numeric array"),
        (dict(arc_lengths=["0.01", "0.02"]), "^arc_lengths: expected a numeric array"),
        (dict(position_std="1e-4"), "^position_std: expected a numeric array"),
        (dict(position_std=True), "^position_std: expected a numeric array"),
    ],
)
def test_measurement_numbers_given_as_strings_or_bools(kwargs, message):
    args = dict(arc_lengths=[0.01, 0.02], positions=[[0, 0, 0.01], [0, 0, 0.02]]) | kwargs
    with pytest.raises(InputError, match=message):
        ShapeMeasurement(**args)
