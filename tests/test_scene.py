import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from hara.errors import HaraInputError
from hara.scene import PROPERTIES, default_scene, load_scene, parse_scene, scene_from_yaml


def test_default_scene_is_the_thesis_scene():
    scene = default_scene()
    assert scene.object_names == (
        "table", "bigtable", "cup", "bowl", "scrubber", "box", "bigbox", "openable_base", "openable_lid",
    )
    cup = scene.object("cup")
    assert cup.shape == "cylinder"
    assert cup.size == pytest.approx((0.08, 0.08, 0.10))
    assert cup.properties == ("movable", "pourable", "drinkable", "scrubbable")
    np.testing.assert_array_equal(cup.property_vector, [1, 0, 1, 0, 1, 0, 0, 1])
    assert scene.property_matrix.shape == (9, len(PROPERTIES))
    assert scene.sizes[scene.index("bigtable")] == pytest.approx([1.6, 0.8, 0.02])
    lid = scene.object("openable_lid")
    assert lid.lid is not None and lid.lid.base == "openable_base"
    assert scene.skeleton.head == "Head" and scene.skeleton.right_hand == "RHand"
    assert scene.headset_id == 10
    assert scene.with_properties("plane") == (0, 1, 5, 6)


def test_scene_round_trips_through_yaml():
    scene = default_scene()
    assert scene_from_yaml(scene.to_yaml()) == scene


def _write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _scene_data() -> dict:
    return default_scene().to_dict()


def test_unknown_property_names_file_object_and_allowed_values(tmp_path):
    data = _scene_data()
    data["objects"][3]["properties"] = ["movable", "edible"]
    path = _write(tmp_path, data)
    with pytest.raises(HaraInputError, match=r"Unknown property 'edible' of object 'cup' in .*scene.yaml; allowed properties are movable, plane"):
        load_scene(path)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("size", [0.08, 0.08], r"The 'size' of object 'cup' in .*scene.yaml must be 3 positive numbers in metres. Got \[0.08, 0.08\] instead."),
        ("size", [0.08, -1, 0.1], r"'size' of object 'cup'"),
        ("shape", "sphere", r"The 'shape' of object 'cup' .* must be one of cube, cylinder. Got 'sphere'"),
        ("color", [1, 1, 1], r"The 'color' of object 'cup' .* 4 numbers \(RGBA\) between 0 and 1"),
        ("weight", 3, r"unknown key 'weight' in object 'cup'; allowed keys are name, type, shape"),
    ],
)
def test_bad_object_values_are_refused(tmp_path, key, value, message):
    data = _scene_data()
    data["objects"][3][key] = value
    with pytest.raises(HaraInputError, match=message):
        load_scene(_write(tmp_path, data))


def test_lid_must_close_an_existing_object(tmp_path):
    data = _scene_data()
    data["objects"][9]["lid"]["base"] = "crate"
    with pytest.raises(HaraInputError, match="the lid 'openable_lid' closes 'crate', which is not an object"):
        load_scene(_write(tmp_path, data))


def test_a_hinge_axis_without_a_direction_is_refused_and_a_huge_one_is_normalized(tmp_path):
    data = _scene_data()
    data["objects"][9]["lid"]["hinge_axis"] = [0, 0, 0]
    with pytest.raises(HaraInputError, match=r"The 'hinge_axis' of .* must be 3 numbers, not all zero"):
        load_scene(_write(tmp_path, data))
    data["objects"][9]["lid"]["hinge_axis"] = [1e200, 0, 1e200]  # its squared length overflows a float
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lid = load_scene(_write(tmp_path, data)).object("openable_lid").lid
    np.testing.assert_allclose(lid.hinge_axis, [np.sqrt(0.5), 0.0, np.sqrt(0.5)])


def test_duplicate_names_and_bad_ids(tmp_path):
    data = _scene_data()
    data["objects"][4]["name"] = "cup"
    with pytest.raises(HaraInputError, match=r"object names must be unique; \['cup'\]"):
        load_scene(_write(tmp_path, data))
    with pytest.raises(HaraInputError, match="object key 'abc' must be an integer rigid-body id"):
        parse_scene({"objects": {"abc": {"name": "x", "size": [1, 1, 1]}}}, source="s.yaml")


def test_skeleton_roles_and_stand_in_rigid_bodies(tmp_path):
    scene = parse_scene(
        {
            "objects": {1: {"name": "table", "size": [1, 1, 0.02], "properties": ["plane"]}},
            "skeleton": {"joints": ["head", "rhand"], "head": "head", "right_hand": "rhand",
                         "rigid_bodies": {"rhand": 21}},
        },
        source="s.yaml",
    )
    assert scene.skeleton.left_hand is None
    assert scene.skeleton.index("rhand") == 1
    assert scene.skeleton.index(None) is None
    assert scene.skeleton.rigid_bodies == {"rhand": 21}
    with pytest.raises(HaraInputError, match=r"'skeleton.head' is 'Kopf', which is not one of the joints"):
        parse_scene({"objects": {1: {"name": "t", "size": [1, 1, 1]}}, "skeleton": {"joints": ["Head"], "head": "Kopf"}}, source="s.yaml")


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(HaraInputError, match="nope.yaml: no such scene file"):
        load_scene(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("objects: [unclosed")
    with pytest.raises(HaraInputError, match=r"bad.yaml, line 1: not valid YAML \(while parsing a flow sequence"):
        load_scene(bad)
    with pytest.raises(HaraInputError, match="'objects' must map rigid-body ids"):
        parse_scene({"objects": []}, source="s.yaml")
    with pytest.raises(HaraInputError, match="unknown key 'object' in the scene"):
        parse_scene({"object": {}}, source="s.yaml")


def test_scene_file_errors_name_the_line(tmp_path):
    path = tmp_path / "scene.yaml"
    path.write_text(
        "objects:\n"
        "  3: {name: cup, size: [0.08, 0.08, 0.1]}\n"
        "  4:\n"
        "    name: bowl\n"
        "    size: [0.2, 0.2]\n"
    )
    with pytest.raises(HaraInputError, match=r"The 'size' of object 'bowl' in line 5 of .*scene.yaml must be 3 positive"):
        load_scene(path)
    path.write_text("objects:\n  3: {name: cup, size: [0.08, 0.08, 0.1]}\n  4: {name: bowl, size: [0.2, 0.2, 0.1], wheels: 4}\n")
    with pytest.raises(HaraInputError, match=r"scene.yaml, line 3: unknown key 'wheels' in object 'bowl'"):
        load_scene(path)


def test_a_scene_file_with_two_objects_under_one_id_is_refused(tmp_path):
    path = tmp_path / "scene.yaml"
    path.write_text(
        "objects:\n"
        "  3: {name: cup, size: [0.08, 0.08, 0.1]}\n"
        "  4: {name: bowl, size: [0.2, 0.2, 0.06]}\n"
        "  3: {name: mug, size: [0.08, 0.08, 0.1]}\n"
    )
    with pytest.raises(HaraInputError, match=r"scene.yaml, line 4: the key '3' is given twice, on lines 2 and 4\.$"):
        load_scene(path)


def test_headset_must_not_be_an_object():
    with pytest.raises(HaraInputError, match="the gaze headset's rigid body 1 is also an object"):
        parse_scene({"objects": {1: {"name": "t", "size": [1, 1, 1]}}, "gaze": {"headset": 1}}, source="s.yaml")
