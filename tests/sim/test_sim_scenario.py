"""Scenario files: the shipped examples load, and every bad key or value is named."""

from importlib import resources
from pathlib import Path

import pytest

from hara.errors import HaraInputError
from hara.sim import Scenario, load_scenario

SCENARIOS = Path(str(resources.files("hara").joinpath("data/scenarios")))


def write(tmp_path: Path, text: str, name: str = "scenario.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_the_thesis_file_spells_out_the_defaults() -> None:
    assert load_scenario(SCENARIOS / "thesis.yaml") == Scenario()


@pytest.mark.parametrize("name", ["thesis.yaml", "no_lead.yaml", "noisy_lab.yaml", "three_actors.yaml"])
def test_shipped_scenarios_load(name: str) -> None:
    scenario = load_scenario(SCENARIOS / name)
    assert scenario.scene.object_names[0] == "table"


def test_values_override_defaults(tmp_path: Path) -> None:
    scenario = load_scenario(
        write(tmp_path, "name: quick\ngaze: {lead_s: 0, noise_deg: 2}\ntiming: {pause_mean_s: 2.5}\n")
    )
    assert scenario.name == "quick"
    assert scenario.gaze.lead_s == (0.0, 0.0)
    assert scenario.gaze.noise_deg == 2.0
    assert scenario.timing.pause_mean_s == 2.5
    assert scenario.timing.scrub_mean_s == Scenario().timing.scrub_mean_s


def test_a_scene_path_is_relative_to_the_scenario(tmp_path: Path) -> None:
    scene_text = (
        (SCENARIOS.parent / "thesis_scene.yaml").read_text(encoding="utf-8").replace("name: thesis", "name: copy")
    )
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "lab.yaml").write_text(scene_text, encoding="utf-8")
    scenario = load_scenario(write(tmp_path, "scene: scenes/lab.yaml\n"))
    assert scenario.scene.name == "copy"


def test_an_embedded_scene_with_an_unlisted_table_gets_a_layout(tmp_path: Path) -> None:
    text = """
scene:
  name: tiny
  objects:
    1: {name: bench, size: [1.2, 0.6, 0.04], properties: [plane, scrubbable]}
    2: {name: mug, size: [0.08, 0.08, 0.1], properties: [movable, pourable, drinkable]}
    3: {name: pot, size: [0.2, 0.2, 0.1], properties: [movable, pourto]}
"""
    scenario = load_scenario(write(tmp_path, text))
    assert scenario.scene.object_names == ("bench", "mug", "pot")
    assert dict(scenario.layout) == {}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "gaze: {gaze_leed: 1}\n",
            r"scenario\.yaml, line 1: unknown key 'gaze_leed' in 'gaze'; allowed keys are lead_s, noise_deg, ",
        ),
        ("gaze_lead: 1\n", r"unknown key 'gaze_lead' in the scenario; allowed keys are name, scene, layout, actors"),
        ("gaze: {noise_deg: -1}\n", r"'gaze\.noise_deg' must be a number >= 0 and <= 45\. Got -1 instead\."),
        (
            "gaze: {lead_s: [1.0, 0.5]}\n",
            r"'gaze\.lead_s' must be a number or two numbers \[min, max\] with 0 <= min <= max",
        ),
        ("timing: {pause_mean_s: fast}\n", r"'timing\.pause_mean_s' must be a number > 0\. Got 'fast' instead\."),
        ("tracking: {dropouts_per_min: true}\n", r"'tracking\.dropouts_per_min' must be a number"),
        (
            "activities: {placing: 0, pouring: 0, drinking: 0, opening: 0, closing: 0, scrubbing: 0}\n",
            r"the activity weights \(placing, pouring, drinking, opening, closing, scrubbing\) must not all be 0",
        ),
        ("activities: {pause_probability: 1.5}\n", r"'activities\.pause_probability' must be a number >= 0 and <= 1"),
        ("actors: []\n", r"'actors' must be a list of at least one actor"),
        (
            "actors: [{name: a, hight_m: 1.7}]\n",
            r"unknown key 'hight_m' in actor 1; allowed keys are name, height_m, speed",
        ),
        ("actors: [{name: a, height_m: 3}]\n", r"'actors\[0\]\.height_m' must be a number >= 1\.2 and <= 2\.2"),
        ("actors: [{name: a}, {name: a}]\n", r"actor names must be unique"),
        (
            "layout: {cup: {position: [0, 0]}}\n",
            r"unknown key 'cup' in 'layout'; allowed keys are the static planes of the scene: table, bigtable",
        ),
        ("layout: {table: {position: [0]}}\n", r"'layout\.table\.position' must be two numbers \[x, y\] in metres"),
        (
            "layout: {table: {height: 1}}\n",
            r"unknown key 'height' in 'layout\.table'; allowed keys are position, top_z, yaw_deg",
        ),
        ("scene: missing.yaml\n", r"'scene' names 'missing\.yaml', which is not a file"),
        ("scene: 3\n", r"'scene' must be a scene file path"),
        ("gaze: 3\n", r"'gaze' must be a mapping with the keys lead_s, noise_deg"),
        ("frame_rate_hz: 0\n", r"'frame_rate_hz' must be a number >= 10 and <= 1000"),
        ("- 1\n- 2\n", r"a scenario file must be a mapping"),
        ("name: ''\n", r"'name' must be a non-empty string"),
    ],
)
def test_invalid_scenarios_name_the_key_and_the_allowed_values(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(HaraInputError, match=message):
        load_scenario(write(tmp_path, text))


def test_an_embedded_scene_error_names_the_scenario(tmp_path: Path) -> None:
    with pytest.raises(HaraInputError, match=r"scenario\.yaml \(embedded scene\), line 1: 'objects' must map"):
        load_scenario(write(tmp_path, "scene: {name: x, objects: {}}\n"))


def test_a_scene_without_tables_is_refused(tmp_path: Path) -> None:
    text = "scene: {objects: {1: {name: mug, size: [0.08, 0.08, 0.1], properties: [movable]}}}\n"
    with pytest.raises(HaraInputError, match=r"the scene needs at least one static plane"):
        load_scenario(write(tmp_path, text))


def test_missing_and_broken_files(tmp_path: Path) -> None:
    with pytest.raises(HaraInputError, match=r"no such scenario file"):
        load_scenario(tmp_path / "nothing.yaml")
    with pytest.raises(HaraInputError, match=r"scenario\.yaml, line 2: not valid YAML \(while parsing a flow sequence"):
        load_scenario(write(tmp_path, "gaze: [unclosed\n"))


def test_errors_name_the_line_of_the_key(tmp_path: Path) -> None:
    with pytest.raises(HaraInputError, match=r"scenario\.yaml, line 3: 'gaze\.noise_deg' must be a number >= 0"):
        load_scenario(write(tmp_path, "name: x\ngaze:\n  noise_deg: -1\n"))
    with pytest.raises(HaraInputError, match=r"scenario\.yaml, line 3: 'actors\[1\]\.height_m' must be a number"):
        load_scenario(write(tmp_path, "actors:\n  - {name: a}\n  - {name: b, height_m: -1}\n"))


def test_a_key_given_twice_is_refused_with_both_lines(tmp_path: Path) -> None:
    text = "gaze:\n  lead_s: 0\n  noise_deg: 1.5\n  lead_s: 0.2\n"
    with pytest.raises(HaraInputError, match=r"scenario\.yaml, line 4: the key 'lead_s' is given twice, on lines 2 and 4\.$"):
        load_scenario(write(tmp_path, text))
