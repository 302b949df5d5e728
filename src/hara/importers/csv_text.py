"""CSV text as rows of cells, for the importers that read other tools' CSV files."""

from __future__ import annotations

import csv
import io

from hara.errors import HaraInputError


def csv_rows(text: str, *, source: str) -> list[list[str]]:
    """The rows of CSV ``text``.

    Raises
    ------
    HaraInputError
        ``"<source>, line N: not CSV (...)."`` where Python's reader gives up: a carriage
        return or NUL inside an unquoted cell (bytes that no CSV writer puts there).
    """
    reader = csv.reader(io.StringIO(text))
    try:
        return list(reader)
    except csv.Error as exc:
        raise HaraInputError(f"{source}, line {reader.line_num}: not CSV ({exc}).") from exc
