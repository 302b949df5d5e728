"""The one reader of hara's YAML files (scenes, scenarios, body maps, bag maps).

Every refusal is a :class:`hara.errors.HaraInputError` with one line,
``"<file>, line N: <problem>."`` (line 1-based; a missing or unreadable file has no line)::

    scene.yaml, line 7: the key 'cup' is given twice, on lines 3 and 7.

Beyond YAML's own syntax the reader refuses

- a key given twice in one mapping (plain YAML keeps the last one and loses the first);
- nesting deeper than :data:`MAX_DEPTH` lists and mappings (a deeper file would exhaust
  Python's recursion limit);
- aliases (``*name``). hara's files are short and written by hand, so aliases save little
  typing, while a few of them can expand to billions of values (the "billion laughs" file)
  that validation, error messages and ``Scene.to_yaml`` would walk. Anchors (``&name``)
  alone are harmless and allowed;
- a file that is not UTF-8 text.

Mappings and lists come back as :class:`YamlMapping` (a ``dict``) and :class:`YamlList` (a
``list``) that remember their lines, so that a caller's own checks can name the line too::

    data = read_yaml(path, what="scene file")
    raise HaraInputError(f"{at_line(path, data, 'objects')}: 'objects' must map ...")
"""

from __future__ import annotations

from collections.abc import Hashable
from pathlib import Path
from typing import Any

import yaml
from yaml.constructor import ConstructorError
from yaml.error import Mark
from yaml.events import AliasEvent, MappingStartEvent, SequenceStartEvent
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from hara.errors import HaraInputError

#: The deepest nesting of lists and mappings a file may have.
MAX_DEPTH = 64

_MERGE_TAG = "tag:yaml.org,2002:merge"


class YamlMapping(dict[Any, Any]):
    """A mapping read from YAML that remembers where it and each of its keys are written.

    Attributes
    ----------
    line : int
        1-based line where the mapping starts (its first key, or its ``{``).
    """

    def __init__(self, items: dict[Any, Any], *, line: int, key_lines: dict[Any, int]) -> None:
        super().__init__(items)
        self.line = line
        self._key_lines = key_lines

    def line_of(self, key: object) -> int:
        """1-based line of ``key``; the mapping's own line when it has no such key."""
        try:
            return self._key_lines.get(key, self.line)
        except TypeError:  # an unhashable key is in no mapping
            return self.line


class YamlList(list[Any]):
    """A list read from YAML that remembers where it and each of its items are written.

    Attributes
    ----------
    line : int
        1-based line where the list starts (its first ``-``, or its ``[``).
    """

    def __init__(self, items: list[Any], *, line: int, item_lines: list[int]) -> None:
        super().__init__(items)
        self.line = line
        self._item_lines = item_lines

    def line_of(self, index: object) -> int:
        """1-based line of item ``index``; the list's own line for an index it does not have."""
        if isinstance(index, int) and not isinstance(index, bool) and -len(self._item_lines) <= index < len(self):
            return self._item_lines[index]
        return self.line


def line_of(value: object, key: object = None) -> int | None:
    """The 1-based line where ``value`` (or its entry ``key``) is written.

    Parameters
    ----------
    value : object
        A mapping or list returned by :func:`read_yaml` or :func:`parse_yaml`, or anything else.
    key : object, optional
        A key of the mapping or an index of the list; when None or absent, the line of ``value``.

    Returns
    -------
    int or None
        None when ``value`` did not come from this module (plain data built in code).
    """
    if isinstance(value, (YamlMapping, YamlList)):
        return value.line if key is None else value.line_of(key)
    return None


def at_line(source: str | Path, value: object, key: object = None) -> str:
    """``"<source>, line N"`` for :func:`line_of` ``(value, key)``, or ``"<source>"`` without a line.

    The start of a one-line message: ``f"{at_line(path, entry, 'size')}: the 'size' ..."``.
    """
    line = line_of(value, key)
    return f"{source}" if line is None else f"{source}, line {line}"


def read_yaml(path: str | Path, *, what: str = "YAML file") -> Any:
    """Read one YAML file: a mapping, a list, a scalar, or None for an empty file.

    Parameters
    ----------
    path : path
    what : str
        What the file is, for messages: "scene file" gives "<path>: no such scene file.".

    Returns
    -------
    YamlMapping, YamlList, str, int, float, bool, date or None

    Raises
    ------
    HaraInputError
        When the file is missing, a folder or unreadable, not UTF-8, not valid YAML, gives a
        key twice, nests deeper than :data:`MAX_DEPTH`, or uses an alias; one line naming the
        file and, where there is one, the line.
    """
    path = Path(path)
    if path.is_dir():
        raise HaraInputError(f"{path}: a folder, not a {what}.")
    if not path.exists():
        raise HaraInputError(f"{path}: no such {what}.")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise HaraInputError(f"{path}: cannot read the {what} ({exc.strerror or exc}).") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise HaraInputError(
            f"{path}, line {line}: not UTF-8 text (byte 0x{raw[exc.start]:02x}); save the {what} as UTF-8."
        ) from exc
    return parse_yaml(text, source=path)


def parse_yaml(text: str, *, source: str | Path) -> Any:
    """Parse YAML text (a file's, or one stored inside a recording) as :func:`read_yaml` does.

    Parameters
    ----------
    text : str
    source : str or path
        Where the text came from, named in messages.

    Raises
    ------
    HaraInputError
        As :func:`read_yaml`, for everything after reading the file.
    """
    try:
        loader = _Loader(text, source=str(source))  # checks the characters already
        try:
            return loader.get_single_data()
        finally:
            loader.dispose()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        problem = ", ".join(part for part in (exc.context, exc.problem) if part)
        where = f"{source}, line {mark.line + 1}" if mark is not None else f"{source}"
        raise HaraInputError(f"{where}: not valid YAML ({_one_line(problem)}).") from exc
    except yaml.reader.ReaderError as exc:
        line = text[: exc.position].count("\n") + 1
        code = ord(exc.character) if isinstance(exc.character, str) else int(exc.character)
        raise HaraInputError(f"{source}, line {line}: not valid YAML (the character #x{code:04x} is not allowed).") from exc
    except yaml.YAMLError as exc:
        raise HaraInputError(f"{source}: not valid YAML ({_one_line(str(exc))}).") from exc


def _one_line(text: str) -> str:
    return " ".join(text.split()).rstrip(".")


class _Loader(yaml.SafeLoader):
    """The pure-Python safe loader (the C one cannot be told to count depth or refuse aliases)."""

    def __init__(self, text: str, *, source: str) -> None:
        super().__init__(text)
        self.source = source
        self.depth = 0

    def refuse(self, mark: Mark, problem: str) -> HaraInputError:
        return HaraInputError(f"{self.source}, line {mark.line + 1}: {problem}.")

    def compose_node(self, parent: Node | None, index: int) -> Node | None:
        if self.check_event(AliasEvent):
            event = self.peek_event()
            raise self.refuse(
                event.start_mark, f"the alias *{event.anchor} is not allowed in hara's files; write the value out"
            )
        if not self.check_event(SequenceStartEvent, MappingStartEvent):
            return super().compose_node(parent, index)
        self.depth += 1
        try:
            if self.depth > MAX_DEPTH:
                raise self.refuse(self.peek_event().start_mark, f"lists and mappings nest deeper than {MAX_DEPTH} levels")
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1

    def construct_object(self, node: Node, deep: bool = False) -> Any:
        try:
            return super().construct_object(node, deep)
        except ValueError as exc:
            # An explicit tag (!!int abc) or an impossible date (2024-13-45) fails in Python's
            # int() or date(), not in PyYAML, and so comes without a mark.
            if isinstance(exc, HaraInputError):
                raise
            raise self.refuse(node.start_mark, f"not valid YAML ({_one_line(str(exc))})") from exc


def _construct_mapping(loader: _Loader, node: MappingNode) -> YamlMapping:
    first_lines: dict[Any, int] = {}
    for key_node, _ in node.value:
        if key_node.tag == _MERGE_TAG:
            continue
        key = loader.construct_object(key_node, deep=True)
        if not isinstance(key, Hashable):
            raise ConstructorError(
                "while constructing a mapping", node.start_mark, "found unhashable key", key_node.start_mark
            )
        line = key_node.start_mark.line + 1
        if key in first_lines:
            written = key_node.value if isinstance(key_node, ScalarNode) else key
            raise loader.refuse(
                key_node.start_mark, f"the key {written!r} is given twice, on lines {first_lines[key]} and {line}"
            )
        first_lines[key] = line
    items = loader.construct_mapping(node, deep=True)  # also merges '<<' keys into node.value
    key_lines = {loader.construct_object(k, deep=True): k.start_mark.line + 1 for k, _ in node.value}
    return YamlMapping(items, line=node.start_mark.line + 1, key_lines=key_lines)


def _construct_list(loader: _Loader, node: SequenceNode) -> YamlList:
    items = loader.construct_sequence(node, deep=True)
    return YamlList(items, line=node.start_mark.line + 1, item_lines=[n.start_mark.line + 1 for n in node.value])


_Loader.add_constructor("tag:yaml.org,2002:map", _construct_mapping)
_Loader.add_constructor("tag:yaml.org,2002:seq", _construct_list)
# So that a value read here can be written back with yaml.safe_dump like the dict or list it is.
yaml.SafeDumper.add_representer(YamlMapping, yaml.SafeDumper.represent_dict)
yaml.SafeDumper.add_representer(YamlList, yaml.SafeDumper.represent_list)
