"""Scenarios: the scene, its layout, the actors, the activity mix, timing and noise levels.

A :class:`Scenario` holds every parameter of the simulated lab; its defaults are the thesis's
setup (chapter 3), chosen so that the label statistics follow thesis Table 3.2. A scenario
file (YAML) overrides any of them::

    name: no-lead
    scene: ../thesis_scene.yaml        # a path relative to this file, or an embedded scene
    layout: {table: {position: [-1.0, -0.4], top_z: 0.75, yaw_deg: 90}}
    actors: [{name: tall, height_m: 1.85, speed: 1.1, right_hand: 0.8}]
    activities: {placing: 0.43, pouring: 0.125, pause_probability: 0.86}
    timing: {pause_mean_s: 3.0, scrub_mean_s: 7.0}
    tracking: {marker_jitter_m: 0.0005, dropouts_per_min: 1.0}
    gaze: {lead_s: 0, noise_deg: 1.5}
    annotator_jitter_s: 0.1

Every key is checked by :func:`load_scenario`; an unknown key or a bad value raises
:class:`hara.errors.HaraInputError` naming the file, the key and what is allowed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hara.errors import HaraInputError
from hara.scene import Scene, default_scene, load_scene, parse_scene
from hara.yaml_file import at_line, read_yaml


def _number(default: float, *, low: float | None = 0.0, high: float | None = None, above: bool = False) -> Any:
    """A float field with allowed bounds (``above``: strictly greater than ``low``)."""
    return field(default=default, metadata={"kind": "number", "low": low, "high": high, "above": above})


def _range(default: tuple[float, float], *, low: float = 0.0, high: float | None = None) -> Any:
    """A (min, max) field; a single number in a file means (value, value)."""
    return field(default=default, metadata={"kind": "range", "low": low, "high": high})


@dataclass(frozen=True)
class ActorSpec:
    """One actor: body size, speed and hand preferences.

    Attributes
    ----------
    name : str
    height_m : float
        Body height; every segment length scales with it.
    speed : float
        Movement and walking speed factor (1 = average, larger is faster).
    right_hand : float
        Probability that a one-handed task uses the right hand.
    both_hands_carry : float
        Probability that a box (movable plane) is carried with both hands.
    both_hands_scrub : float
        Probability that the other hand holds a movable object (the cup) while it is scrubbed.
    """

    name: str = "actor"
    height_m: float = _number(1.75, low=1.2, high=2.2)
    speed: float = _number(1.0, low=0.3, high=3.0)
    right_hand: float = _number(0.8, high=1.0)
    both_hands_carry: float = _number(0.8, high=1.0)
    both_hands_scrub: float = _number(0.7, high=1.0)


@dataclass(frozen=True)
class ActivityMix:
    """Shares of the instructions the recording script gives, and how often a pause follows.

    The script draws instructions without replacement from a shuffled bag of 40 in these
    proportions (a balanced random selection, as the thesis's script aimed for), skipping
    those that are not possible in the current state (the box must be open to close it).
    Each instruction causes a reaching first; pouring, drinking and scrubbing a placing after.

    Attributes
    ----------
    placing, pouring, drinking, opening, closing, scrubbing : float
        Relative weights (>= 0, not all 0).
    pause_probability : float
        Probability of a null pause between two instructions; otherwise the next reach
        follows at once.
    """

    placing: float = _number(0.40)
    pouring: float = _number(0.12)
    drinking: float = _number(0.09)
    opening: float = _number(0.115)
    closing: float = _number(0.115)
    scrubbing: float = _number(0.16)
    pause_probability: float = _number(0.83, high=1.0)

    def weights(self) -> dict[str, float]:
        """Instruction weights by label name."""
        return {
            "placing": self.placing,
            "pouring": self.pouring,
            "drinking": self.drinking,
            "opening": self.opening,
            "closing": self.closing,
            "scrubbing": self.scrubbing,
        }


@dataclass(frozen=True)
class Timing:
    """Durations and speeds of the actor's movements; seconds, metres, degrees.

    Attributes
    ----------
    pause_mean_s, pause_shape, pause_min_s : float
        Null pauses between instructions: gamma distributed with this mean and shape.
    edge_pause_s : (float, float)
        Range of the null at the start and the end of a session.
    fitts_intercept_s, fitts_slope_s : float
        Fitts's law ``MT = a + b log2(1 + D / W)`` for reaches and transports.
    variability : float
        Log standard deviation of movement durations.
    reaction_s : (float, float)
        Time from the gaze landing on a target to the hand starting to move.
    release_s : (float, float)
        Time the hand stays on an object after setting it down or letting go.
    walk_speed_m_s, turn_speed_deg_s : float
        Walking between the tables.
    pour_tilt_deg, pour_hold_s, drink_tilt_deg, drink_hold_s : (float, float)
        Tilt of the cup and how long it is held there.
    lid_open_deg : (float, float)
        How far the lid is opened about its hinge.
    open_s, close_s : (float, float)
        How long turning the lid open or closed takes (before letting go).
    scrub_mean_s, scrub_shape : float
        Duration of the scrubbing strokes (gamma).
    scrub_frequency_hz : (float, float)
        Back-and-forth frequency of the strokes.
    """

    pause_mean_s: float = _number(3.0, above=True)
    pause_shape: float = _number(2.0, above=True)
    pause_min_s: float = _number(0.4)
    edge_pause_s: tuple[float, float] = _range((0.5, 1.5))
    fitts_intercept_s: float = _number(0.25)
    fitts_slope_s: float = _number(0.15)
    variability: float = _number(0.15, high=1.0)
    reaction_s: tuple[float, float] = _range((0.05, 0.15))
    release_s: tuple[float, float] = _range((0.15, 0.4))
    walk_speed_m_s: float = _number(0.85, above=True)
    turn_speed_deg_s: float = _number(150.0, above=True)
    pour_tilt_deg: tuple[float, float] = _range((135.0, 155.0), high=180.0)
    pour_hold_s: tuple[float, float] = _range((0.2, 0.7))
    drink_tilt_deg: tuple[float, float] = _range((80.0, 100.0), high=180.0)
    drink_hold_s: tuple[float, float] = _range((0.2, 0.7))
    lid_open_deg: tuple[float, float] = _range((100.0, 120.0), high=180.0)
    open_s: tuple[float, float] = _range((0.7, 1.4))
    close_s: tuple[float, float] = _range((0.6, 1.1))
    scrub_mean_s: float = _number(7.0, above=True)
    scrub_shape: float = _number(6.0, above=True)
    scrub_frequency_hz: tuple[float, float] = _range((1.2, 2.0), low=0.1)


@dataclass(frozen=True)
class TrackingNoise:
    """Motion-capture realism (thesis A.1).

    Attributes
    ----------
    marker_jitter_m : float
        Standard deviation of position noise per axis and frame; orientations get a matching
        angular noise (jitter over a 5 cm marker spread).
    dropouts_per_min : float
        Rate of rigid-body dropouts (NaN runs) per rigid body and minute.
    dropout_mean_s : float
        Mean length of a dropout.
    head_glitches_per_min : float
        Rate of wrong head orientations caused by the headset markers near the head.
    head_glitch_mean_s : float
        Mean length of a head glitch.
    """

    marker_jitter_m: float = _number(0.0005, high=0.05)
    dropouts_per_min: float = _number(1.0, high=60.0)
    dropout_mean_s: float = _number(0.25, above=True, high=10.0)
    head_glitches_per_min: float = _number(0.3, high=60.0)
    head_glitch_mean_s: float = _number(0.4, above=True, high=10.0)


@dataclass(frozen=True)
class GazeModel:
    """The eye tracker and where the actor looks.

    Attributes
    ----------
    lead_s : (float, float)
        Eye-hand span: the gaze lands on an object this long (uniform in the range) before
        the hand grasps it, and never after the hand starts moving. ``0`` (or ``[0, 0]``)
        means no lead: gaze and hand arrive together (an ablation).
    noise_deg : float
        RMS angular error of valid samples.
    blinks_per_min, blink_mean_s : float
        Blinks give invalid samples (confidence 0).
    rate_hz : float
        Mean sample rate of the tracker.
    timestamp_jitter : float
        Relative standard deviation of the sample intervals.
    fixation_mean_s : float
        Mean fixation length while the gaze wanders during null.
    """

    lead_s: tuple[float, float] = _range((0.5, 1.0), high=5.0)
    noise_deg: float = _number(1.5, high=45.0)
    blinks_per_min: float = _number(15.0, high=120.0)
    blink_mean_s: float = _number(0.15, above=True, high=2.0)
    rate_hz: float = _number(200.0, low=10.0, high=2000.0)
    timestamp_jitter: float = _number(0.15, high=0.9)
    fixation_mean_s: float = _number(0.45, low=0.05, high=10.0)


@dataclass(frozen=True)
class TablePlacement:
    """Where a static plane (a table) stands.

    Attributes
    ----------
    position : (float, float)
        Centre on the floor, metres.
    top_z : float
        Height of the top surface, metres.
    yaw_deg : float
        Rotation about z; the actor works at the table's local -y side.
    """

    position: tuple[float, float] = (0.0, 0.0)
    top_z: float = _number(0.75, above=True, high=3.0)
    yaw_deg: float = _number(0.0, low=-360.0, high=360.0)


def _thesis_layout() -> dict[str, TablePlacement]:
    # An L-shaped corner of the 3 x 4 m capture area: the big table along one wall, the small
    # one along the other, both facing the open floor where the actor walks.
    return {
        "bigtable": TablePlacement(position=(0.3, 0.9), top_z=0.75, yaw_deg=0.0),
        "table": TablePlacement(position=(-1.0, -0.4), top_z=0.75, yaw_deg=90.0),
    }


def _thesis_actors() -> tuple[ActorSpec, ...]:
    return (
        ActorSpec(name="actor1", height_m=1.80, speed=1.0, right_hand=0.8),
        ActorSpec(name="actor2", height_m=1.65, speed=0.85, right_hand=0.75),
    )


@dataclass(frozen=True)
class Scenario:
    """Everything that shapes a simulated session; the defaults are the thesis's lab.

    Attributes
    ----------
    name : str
    scene : Scene
        Objects and skeleton; the same for every session.
    layout : Mapping of str to TablePlacement
        Where the static planes stand; a static plane not listed is placed automatically.
    actors : tuple of ActorSpec
        Sessions alternate between them.
    activities : ActivityMix
    timing : Timing
    tracking : TrackingNoise
    gaze : GazeModel
    annotator_jitter_s : float
        Standard deviation of noise added to every segment boundary (0 = exact).
    frame_rate_hz : float
        Motion-capture frame rate.
    """

    name: str = "thesis"
    scene: Scene = field(default_factory=default_scene)
    layout: Mapping[str, TablePlacement] = field(default_factory=_thesis_layout)
    actors: tuple[ActorSpec, ...] = field(default_factory=_thesis_actors)
    activities: ActivityMix = field(default_factory=ActivityMix)
    timing: Timing = field(default_factory=Timing)
    tracking: TrackingNoise = field(default_factory=TrackingNoise)
    gaze: GazeModel = field(default_factory=GazeModel)
    annotator_jitter_s: float = _number(0.0, high=5.0)
    frame_rate_hz: float = _number(120.0, low=10.0, high=1000.0)

    def without_noise(self) -> Scenario:
        """The same scenario with perfect tracking and noise-free gaze (for tests and ablations)."""
        return dataclasses.replace(
            self,
            tracking=TrackingNoise(marker_jitter_m=0.0, dropouts_per_min=0.0, head_glitches_per_min=0.0),
            gaze=dataclasses.replace(self.gaze, noise_deg=0.0, blinks_per_min=0.0, timestamp_jitter=0.0),
            annotator_jitter_s=0.0,
        )


# --------------------------------------------------------------------------------------
# Loading and validation

_SECTIONS: dict[str, type] = {
    "activities": ActivityMix,
    "timing": Timing,
    "tracking": TrackingNoise,
    "gaze": GazeModel,
}
_TOP_KEYS = ("name", "scene", "layout", "actors", *_SECTIONS, "annotator_jitter_s", "frame_rate_hz")


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path : path
        A YAML file; a ``scene`` path in it is relative to the file's folder.

    Returns
    -------
    Scenario

    Raises
    ------
    HaraInputError
        When the file is missing or not YAML (see :func:`hara.yaml_file.read_yaml`), or a key
        or value is not allowed; the message names the file, the line, the key and the
        allowed keys or values.
    """
    path = Path(path)
    data = read_yaml(path, what="scenario file")
    return parse_scenario(data if data is not None else {}, source=path.name, folder=path.parent)


def parse_scenario(data: Any, *, source: str = "<scenario>", folder: Path | None = None) -> Scenario:
    """Validate plain data (as loaded from YAML) and build a :class:`Scenario`.

    Parameters
    ----------
    data : mapping
    source : str
        Named in error messages.
    folder : Path, optional
        Folder that a ``scene`` path is relative to (the current folder when None).

    Raises
    ------
    HaraInputError
    """
    if not isinstance(data, Mapping):
        raise HaraInputError(
            f"{at_line(source, data)}: a scenario file must be a mapping; allowed keys are {', '.join(_TOP_KEYS)}."
        )
    _check_keys(data, _TOP_KEYS, source, "the scenario")
    values: dict[str, Any] = {}
    if "name" in data:
        if not isinstance(data["name"], str) or not data["name"].strip():
            raise HaraInputError(
                f"{at_line(source, data, 'name')}: 'name' must be a non-empty string. Got {data['name']!r} instead."
            )
        values["name"] = data["name"]
    else:
        values["name"] = Path(source).stem if source != "<scenario>" else "scenario"
    if "scene" in data:
        scene = _parse_scene_entry(data["scene"], source, folder, at_line(source, data, "scene"))
    else:
        scene = default_scene()
    values["scene"] = scene
    for key, cls in _SECTIONS.items():
        if key in data:
            values[key] = _parse_section(data[key], cls, source, key, at_line(source, data, key))
    for key in ("annotator_jitter_s", "frame_rate_hz"):
        if key in data:
            spec = {f.name: f for f in dataclasses.fields(Scenario)}[key]
            values[key] = _parse_value(data[key], spec, at_line(source, data, key), key)
    if "actors" in data:
        values["actors"] = _parse_actors(data["actors"], source, at_line(source, data, "actors"))
    layout = dict(_thesis_layout())
    if "layout" in data:
        layout.update(_parse_layout(data["layout"], scene, source, at_line(source, data, "layout")))
    values["layout"] = {name: place for name, place in layout.items() if name in scene.object_names}
    scenario = Scenario(**values)
    _check_scenario(scenario, source)
    return scenario


def _check_keys(entry: Mapping[Any, Any], allowed: tuple[str, ...], source: str, where: str) -> None:
    for key in entry:
        if key not in allowed:
            raise HaraInputError(
                f"{at_line(source, entry, key)}: unknown key {key!r} in {where}; allowed keys are {', '.join(allowed)}."
            )


def _parse_section(raw: Any, cls: type, source: str, section: str, at: str) -> Any:
    """One section; ``at`` is ``source`` with the line of the section's key, for messages."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if not isinstance(raw, Mapping):
        raise HaraInputError(
            f"{at}: {section!r} must be a mapping with the keys {', '.join(fields)}. Got {raw!r} instead."
        )
    _check_keys(raw, tuple(fields), source, repr(section))
    values = {
        key: _parse_value(value, fields[key], at_line(source, raw, key), f"{section}.{key}")
        for key, value in raw.items()
    }
    return cls(**values)


def _is_number(value: Any) -> bool:
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and value == value
        and abs(value) != float("inf")
    )


def _bounds_text(low: float | None, high: float | None, above: bool) -> str:
    parts = []
    if low is not None:
        parts.append(f"{'>' if above else '>='} {low:g}")
    if high is not None:
        parts.append(f"<= {high:g}")
    return " and ".join(parts)


def _parse_value(value: Any, spec: dataclasses.Field[Any], source: str, key: str) -> Any:
    kind = spec.metadata.get("kind")
    low, high = spec.metadata.get("low"), spec.metadata.get("high")
    if kind == "number":
        above = bool(spec.metadata.get("above"))
        ok = _is_number(value)
        if ok and low is not None:
            ok = value > low if above else value >= low
        if ok and high is not None:
            ok = value <= high
        if not ok:
            raise HaraInputError(
                f"{source}: {key!r} must be a number {_bounds_text(low, high, above)}. Got {value!r} instead."
            )
        return float(value)
    if kind == "range":
        pair = [value, value] if _is_number(value) else value
        ok = isinstance(pair, (list, tuple)) and len(pair) == 2 and all(_is_number(v) for v in pair)
        if ok:
            ok = low <= pair[0] <= pair[1] and (high is None or pair[1] <= high)
        if not ok:
            upper = f" <= {high:g}" if high is not None else ""
            raise HaraInputError(
                f"{source}: {key!r} must be a number or two numbers [min, max] with "
                f"{low:g} <= min <= max{upper}. Got {value!r} instead."
            )
        return (float(pair[0]), float(pair[1]))
    if not isinstance(value, str) or not value.strip():
        raise HaraInputError(f"{source}: {key!r} must be a non-empty string. Got {value!r} instead.")
    return value


def _parse_scene_entry(raw: Any, source: str, folder: Path | None, at: str) -> Scene:
    if isinstance(raw, str):
        scene_path = Path(raw)
        if not scene_path.is_absolute():
            scene_path = (folder or Path.cwd()) / scene_path
        if not scene_path.is_file():
            raise HaraInputError(f"{at}: 'scene' names {raw!r}, which is not a file (looked for {scene_path}).")
        return load_scene(scene_path)
    if isinstance(raw, Mapping):
        return parse_scene(raw, source=f"{source} (embedded scene)")
    raise HaraInputError(
        f"{at}: 'scene' must be a scene file path (relative to the scenario) or an embedded scene mapping. "
        f"Got {raw!r} instead."
    )


def _parse_actors(raw: Any, source: str, at: str) -> tuple[ActorSpec, ...]:
    fields = {f.name: f for f in dataclasses.fields(ActorSpec)}
    if not isinstance(raw, list) or not raw:
        raise HaraInputError(
            f"{at}: 'actors' must be a list of at least one actor (mappings with {', '.join(fields)})."
        )
    actors = []
    for number, entry in enumerate(raw, start=1):
        where = f"actor {number}"
        if not isinstance(entry, Mapping):
            raise HaraInputError(
                f"{at_line(source, raw, number - 1)}: {where} must be a mapping with the keys {', '.join(fields)}."
            )
        _check_keys(entry, tuple(fields), source, where)
        values = {
            key: _parse_value(value, fields[key], at_line(source, entry, key), f"actors[{number - 1}].{key}")
            for key, value in entry.items()
        }
        values.setdefault("name", f"actor{number}")
        actors.append(ActorSpec(**values))
    names = [a.name for a in actors]
    if len(set(names)) != len(names):
        raise HaraInputError(f"{at}: actor names must be unique. Got {names} instead.")
    return tuple(actors)


def _static_planes(scene: Scene) -> list[str]:
    return [o.name for o in scene.objects if o.has("plane") and not o.has("movable")]


def _parse_layout(raw: Any, scene: Scene, source: str, at: str) -> dict[str, TablePlacement]:
    allowed = _static_planes(scene)
    if not isinstance(raw, Mapping):
        raise HaraInputError(f"{at}: 'layout' must map static planes ({', '.join(allowed)}) to placements.")
    fields = {f.name: f for f in dataclasses.fields(TablePlacement)}
    layout = {}
    for name, entry in raw.items():
        if name not in allowed:
            raise HaraInputError(
                f"{at_line(source, raw, name)}: unknown key {name!r} in 'layout'; allowed keys are the static planes "
                f"of the scene: {', '.join(allowed)}."
            )
        if not isinstance(entry, Mapping):
            raise HaraInputError(
                f"{at_line(source, raw, name)}: 'layout.{name}' must be a mapping with the keys {', '.join(fields)}."
            )
        _check_keys(entry, tuple(fields), source, f"'layout.{name}'")
        values: dict[str, Any] = {}
        for key, value in entry.items():
            if key == "position":
                ok = isinstance(value, (list, tuple)) and len(value) == 2 and all(_is_number(v) for v in value)
                if not ok:
                    raise HaraInputError(
                        f"{at_line(source, entry, key)}: 'layout.{name}.position' must be two numbers [x, y] in metres. "
                        f"Got {value!r} instead."
                    )
                values[key] = (float(value[0]), float(value[1]))
            else:
                values[key] = _parse_value(value, fields[key], at_line(source, entry, key), f"layout.{name}.{key}")
        layout[str(name)] = TablePlacement(**values)
    return layout


def _check_scenario(scenario: Scenario, source: str) -> None:
    if not _static_planes(scenario.scene):
        raise HaraInputError(
            f"{source}: the scene needs at least one static plane (a table: 'plane' but not 'movable')."
        )
    if sum(scenario.activities.weights().values()) <= 0:
        raise HaraInputError(
            f"{source}: the activity weights ({', '.join(scenario.activities.weights())}) must not all be 0."
        )
    skeleton = scenario.scene.skeleton
    if skeleton.head is None or skeleton.left_hand is None or skeleton.right_hand is None:
        raise HaraInputError(f"{source}: the simulator needs a skeleton with head, left_hand and right_hand joints.")
