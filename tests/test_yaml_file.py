"""The one YAML reader: every refusal is one line naming the file and the line."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest
import yaml

from hara.errors import HaraInputError
from hara.yaml_file import MAX_DEPTH, YamlList, YamlMapping, _Loader, at_line, line_of, parse_yaml, read_yaml


def write(tmp_path: Path, text: str | bytes, name: str = "f.yaml") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def refusal(text: str) -> str:
    with pytest.raises(HaraInputError) as info:
        parse_yaml(text, source="f.yaml")
    message = str(info.value)
    assert "\n" not in message and message.endswith(".")
    return message


# --------------------------------------------------------------------------------------
# Reading the file


def test_reads_mappings_lists_scalars_and_empty_files(tmp_path: Path) -> None:
    data = read_yaml(write(tmp_path, "name: lab\nobjects:\n  3: {name: cup, size: [0.08, 0.08, 0.1]}\n"))
    assert data == {"name": "lab", "objects": {3: {"name": "cup", "size": [0.08, 0.08, 0.1]}}}
    assert isinstance(data, YamlMapping) and isinstance(data["objects"][3]["size"], YamlList)
    assert read_yaml(write(tmp_path, "- 1\n- two\n")) == [1, "two"]
    assert read_yaml(write(tmp_path, "3.5\n")) == 3.5
    assert read_yaml(write(tmp_path, "")) is None
    assert read_yaml(write(tmp_path, "# only a comment\n")) is None
    assert read_yaml(write(tmp_path, "\ufeffa: 1\n")) == {"a": 1}  # a byte order mark is fine


def test_a_missing_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(HaraInputError, match=r"^.*nothing\.yaml: no such scene file\.$"):
        read_yaml(tmp_path / "nothing.yaml", what="scene file")


def test_a_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(HaraInputError, match=r"^.*: a folder, not a bag map file\.$"):
        read_yaml(tmp_path, what="bag map file")


def test_an_unreadable_file_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = write(tmp_path, "a: 1\n")

    def refuse(self: Path) -> bytes:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "read_bytes", refuse)
    with pytest.raises(HaraInputError, match=r"f\.yaml: cannot read the scenario file \(Permission denied\)\.$"):
        read_yaml(path, what="scenario file")


def test_a_file_that_is_not_utf8_names_the_line_of_the_first_bad_byte(tmp_path: Path) -> None:
    path = write(tmp_path, b"name: lab\nobjects:\n  3: {name: caf\xe9}\n")
    with pytest.raises(HaraInputError, match=r"f\.yaml, line 3: not UTF-8 text \(byte 0xe9\); save the scene file as UTF-8\.$"):
        read_yaml(path, what="scene file")
    utf16 = write(tmp_path, "a: 1\n".encode("utf-16"))
    with pytest.raises(HaraInputError, match=r"f\.yaml, line 1: not UTF-8 text \(byte 0xff\)"):
        read_yaml(utf16)


# --------------------------------------------------------------------------------------
# YAML syntax


def test_a_syntax_error_names_the_line_of_the_problem(tmp_path: Path) -> None:
    path = write(tmp_path, "name: lab\nobjects:\n  3: {name: cup\n  4: {name: bowl}\n")
    with pytest.raises(HaraInputError, match=r"f\.yaml, line 4: not valid YAML \(while parsing a flow mapping, "
                                             r"expected ',' or '}', but got ':'\)\.$"):
        read_yaml(path)
    assert refusal("a: 1\nb: c: d\n") == "f.yaml, line 2: not valid YAML (mapping values are not allowed here)."
    assert refusal("a:\n\tb: 1\n").startswith("f.yaml, line 2: not valid YAML (while scanning for the next token, "
                                              "found character '\\t' that cannot start any token")
    assert refusal("a: 1\n---\nb: 2\n") == (
        "f.yaml, line 2: not valid YAML (expected a single document in the stream, but found another document)."
    )


def test_a_control_character_is_refused_with_its_line() -> None:
    assert refusal("a: 1\nb: \x01\n") == "f.yaml, line 2: not valid YAML (the character #x0001 is not allowed)."


def test_values_that_python_cannot_build_are_refused_with_their_line() -> None:
    assert refusal("a: 1\nwhen: 2024-13-45\n") == "f.yaml, line 2: not valid YAML (month must be in 1..12)."
    assert refusal("a: !!int abc\n") == "f.yaml, line 1: not valid YAML (invalid literal for int() with base 10: 'abc')."
    assert refusal("a: 1\nb: !!python/object:os.system x\n").startswith(
        "f.yaml, line 2: not valid YAML (could not determine a constructor for the tag"
    )
    assert refusal("? [a, b]\n: 1\n") == "f.yaml, line 1: not valid YAML (while constructing a mapping, found unhashable key)."


def test_yaml_errors_without_a_mark_still_name_the_file(monkeypatch: pytest.MonkeyPatch) -> None:
    def unmarked(self: _Loader) -> None:
        raise yaml.MarkedYAMLError(problem="something odd")

    monkeypatch.setattr(_Loader, "get_single_data", unmarked)
    assert refusal("a: 1\n") == "f.yaml: not valid YAML (something odd)."

    def plain(self: _Loader) -> None:
        raise yaml.YAMLError("something else\n  on two lines")

    monkeypatch.setattr(_Loader, "get_single_data", plain)
    assert refusal("a: 1\n") == "f.yaml: not valid YAML (something else on two lines)."


# --------------------------------------------------------------------------------------
# What plain YAML allows and hara refuses


def test_a_key_given_twice_names_the_key_and_both_lines() -> None:
    assert refusal("name: a\nobjects: {}\nname: b\n") == "f.yaml, line 3: the key 'name' is given twice, on lines 1 and 3."
    text = "objects:\n  3: {name: cup}\n  4: {name: bowl}\n  3: {name: mug}\n"
    assert refusal(text) == "f.yaml, line 4: the key '3' is given twice, on lines 2 and 4."
    assert refusal("a: {b: 1,\n    b: 2}\n") == "f.yaml, line 2: the key 'b' is given twice, on lines 1 and 2."
    # Keys that Python cannot tell apart are one key, too: 1 and true.
    assert refusal("1: a\ntrue: b\n") == "f.yaml, line 2: the key 'true' is given twice, on lines 1 and 2."
    # A key may override one that '<<' merges in; that is what merging is for.
    assert parse_yaml("m:\n  <<: {a: 1, b: 2}\n  a: 3\n", source="f.yaml") == {"m": {"a": 3, "b": 2}}
    assert parse_yaml("a: 1\nA: 2\n'1': 3\n1: 4\n", source="f.yaml") == {"a": 1, "A": 2, "1": 3, 1: 4}


def test_nesting_is_bounded() -> None:
    assert parse_yaml("[" * MAX_DEPTH + "]" * MAX_DEPTH, source="f.yaml") is not None
    too_deep = f"f.yaml, line 1: lists and mappings nest deeper than {MAX_DEPTH} levels."
    assert refusal("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1)) == too_deep
    # Far past Python's recursion limit: still one line, no RecursionError.
    assert refusal("[" * 100_000 + "]" * 100_000) == too_deep
    block = "".join("  " * level + "k:\n" for level in range(MAX_DEPTH + 1)) + "  " * (MAX_DEPTH + 1) + "v\n"
    assert refusal(block) == f"f.yaml, line {MAX_DEPTH + 1}: lists and mappings nest deeper than {MAX_DEPTH} levels."


def test_aliases_are_refused_and_anchors_alone_are_fine() -> None:
    assert refusal("white: &w [1, 1, 1, 1]\ncup: {color: *w}\n") == (
        "f.yaml, line 2: the alias *w is not allowed in hara's files; write the value out."
    )
    laughs = "a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 9)}]\n" for i in range(8)
    )
    assert refusal(laughs) == "f.yaml, line 2: the alias *a is not allowed in hara's files; write the value out."
    assert refusal("m:\n  <<: *base\n").startswith("f.yaml, line 2: the alias *base is not allowed")
    assert parse_yaml("white: &w [1, 1, 1, 1]\n", source="f.yaml") == {"white": [1, 1, 1, 1]}


# --------------------------------------------------------------------------------------
# Lines for the callers' own messages


def test_values_remember_their_lines() -> None:
    text = (
        "name: lab\n"                             # 1
        "objects:\n"                              # 2
        "  3: {name: cup,\n"                      # 3
        "      size: [0.08, 0.08]}\n"             # 4
        "  4:\n"                                  # 5
        "    name: bowl\n"                        # 6
        "actors:\n"                               # 7
        "  - {name: a}\n"                         # 8
        "  - name: b\n"                           # 9
    )
    data = parse_yaml(text, source="scene.yaml")
    objects = data["objects"]
    assert (line_of(data), line_of(data, "name"), line_of(data, "objects")) == (1, 1, 2)
    assert (line_of(objects), line_of(objects, 3), line_of(objects, 4)) == (3, 3, 5)
    assert line_of(objects[3], "size") == 4 and line_of(objects[3]["size"]) == 4
    assert line_of(objects[4], "name") == 6
    assert line_of(objects[4], "size") == 6  # a key the mapping lacks: the mapping's own line
    assert line_of(objects, [1]) == 3  # not even a possible key
    assert (line_of(data["actors"]), line_of(data["actors"], 0), line_of(data["actors"], 1)) == (8, 8, 9)
    assert line_of(data["actors"], -1) == 9 and line_of(data["actors"], 7) == 8
    assert at_line("scene.yaml", objects[3], "size") == "scene.yaml, line 4"
    message = f"{at_line('scene.yaml', objects[3], 'size')}: the 'size' of object 'cup' must be 3 positive numbers"
    assert message == "scene.yaml, line 4: the 'size' of object 'cup' must be 3 positive numbers"


def test_data_built_in_code_has_no_lines() -> None:
    assert line_of({"a": 1}, "a") is None and line_of([1], 0) is None and line_of("text") is None
    assert at_line("s.yaml", {"size": [1, 2]}, "size") == "s.yaml"
    assert at_line(Path("s.yaml"), None) == "s.yaml"


def test_values_behave_as_the_dicts_and_lists_they_are() -> None:
    data = parse_yaml("b: [1, 2]\na: {c: 3}\n", source="f.yaml")
    assert data == {"b": [1, 2], "a": {"c": 3}} and list(data) == ["b", "a"]
    assert yaml.safe_load(yaml.safe_dump(data)) == data
    copied = pickle.loads(pickle.dumps(data))
    assert copied == data and line_of(copied, "a") == 2 and line_of(copied["b"], 1) == 1
