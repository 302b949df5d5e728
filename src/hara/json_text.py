"""JSON text stored inside hara's files (recording metadata, model configs), read with bounded nesting.

``json.loads`` recurses once per level of nesting, so a few hundred thousand ``[`` exhaust
Python's recursion limit; and a merely deep value (a thousand levels) later breaks code that
walks it. hara's JSON is shallow, so nesting beyond :data:`MAX_DEPTH` is refused, like the
YAML reader's (:data:`hara.yaml_file.MAX_DEPTH`).
"""

from __future__ import annotations

import json
from typing import Any

from hara.errors import HaraInputError

#: The deepest nesting of lists and objects accepted.
MAX_DEPTH = 64


def parse_json(text: str | bytes, *, source: str) -> Any:
    """Parse JSON text whose lists and objects nest at most :data:`MAX_DEPTH` deep.

    Parameters
    ----------
    text : str or bytes
        UTF-8 JSON text.
    source : str
        What holds the text, for messages: "model.hara: the model file's config.json".

    Raises
    ------
    HaraInputError
        ``"<source> is not JSON (...)."`` for text that is not UTF-8 JSON, and
        ``"<source> nests deeper than 64 levels."`` for deeper nesting.
    """
    try:
        value = json.loads(text)
    except RecursionError:
        raise HaraInputError(f"{source} nests deeper than {MAX_DEPTH} levels.") from None
    except (ValueError, TypeError) as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        raise HaraInputError(f"{source} is not JSON ({exc}).") from exc
    if json_depth(value) > MAX_DEPTH:
        raise HaraInputError(f"{source} nests deeper than {MAX_DEPTH} levels.")
    return value


def json_depth(value: Any) -> int:
    """How deep lists and objects nest in a parsed JSON value (0 for a scalar), without recursion."""
    deepest = 0
    pending: list[tuple[Any, int]] = [(value, 0)]
    while pending:
        item, depth = pending.pop()
        if isinstance(item, dict):
            children: Any = item.values()
        elif isinstance(item, list):
            children = item
        else:
            deepest = max(deepest, depth)
            continue
        deepest = max(deepest, depth + 1)
        if depth + 1 > MAX_DEPTH:  # deep enough to refuse: no need to walk the rest
            return depth + 1
        pending.extend((child, depth + 1) for child in children)
    return deepest
