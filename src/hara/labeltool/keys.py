"""The labeling tool's keys: one table that makes the window's actions, its help overlay and the README list.

Each :class:`Key` names an action of :class:`hara.labeltool.window.LabelWindow` (a method
``do_<action>``), the key sequences that trigger it (Qt's portable text form) and what it does.
"""

from __future__ import annotations

import html
from dataclasses import dataclass


@dataclass(frozen=True)
class Key:
    """One action and its keys.

    Attributes
    ----------
    action : str
        The window method ``do_<action>`` the keys call.
    sequences : tuple of str
        Key sequences in Qt's portable form ("S", "Shift+M", "Ctrl+Shift+Z").
    help : str
        What the action does, for the help overlay.
    group : str
        The heading it is listed under.
    argument : int or None
        Passed to the action (the label id of a number key).
    """

    action: str
    sequences: tuple[str, ...]
    help: str
    group: str
    argument: int | None = None


KEYS: tuple[Key, ...] = (
    Key("play", ("Space",), "play / pause at the current speed (1x to start)", "Playback"),
    Key("faster", ("]",), "play faster (up to 32x)", "Playback"),
    Key("slower", ("[",), "play slower (down to 1/8x)", "Playback"),
    Key("step", ("Right",), "1 s forward", "Playback", 1),
    Key("step", ("Left",), "1 s back", "Playback", -1),
    Key("step", ("Shift+Right",), "10 s forward", "Playback", 10),
    Key("step", ("Shift+Left",), "10 s back", "Playback", -10),
    Key("frame", (".",), "next frame", "Playback", 1),
    Key("frame", (",",), "previous frame", "Playback", -1),
    Key("home", ("Home",), "start of the session", "Playback", 0),
    Key("home", ("End",), "end of the session", "Playback", 1),
    Key("boundary", ("Ctrl+Right",), "next boundary", "Navigate", 1),
    Key("boundary", ("Ctrl+Left",), "previous boundary", "Navigate", -1),
    Key("unlabeled", ("U",), "next unlabeled (background) segment", "Navigate", 1),
    Key("unlabeled", ("Shift+U",), "previous unlabeled segment", "Navigate", -1),
    Key("unsure", ("L",), "next low-confidence segment (a model's pre-labels)", "Navigate", 1),
    Key("unsure", ("Shift+L",), "previous low-confidence segment", "Navigate", -1),
    Key("zoom", ("=", "+"), "detail strip: narrower time window", "Navigate", -1),
    Key("zoom", ("-",), "detail strip: wider time window", "Navigate", 1),
    Key("session", ("PgDown",), "next session of the folder", "Navigate", 1),
    Key("session", ("PgUp",), "previous session of the folder", "Navigate", -1),
    Key("split", ("S",), "split the segment here", "Edit"),
    Key("merge_previous", ("M",), "merge this segment into the previous one (takes its label)", "Edit"),
    Key("merge_next", ("Shift+M",), "merge this segment into the next one (takes its label)", "Edit"),
    *(Key("set_label", (str(n),), "label this segment with label n (the list on the right)", "Edit", n)
      for n in range(10)),
    Key("move_boundary", ("B",), "move the nearest boundary here", "Edit"),
    Key("delete_boundary", ("Delete", "Backspace"), "delete the nearest boundary (this segment's label spreads)",
        "Edit"),
    Key("add_label", ("Ctrl+L",), "add a label to the vocabulary", "Edit"),
    Key("take_prelabels", ("P",), "take the model's labels (--model, --predictions) for the whole session",
        "Edit"),
    Key("undo", ("Ctrl+Z",), "undo (without limit)", "Edit"),
    Key("redo", ("Ctrl+Shift+Z", "Ctrl+Y"), "redo", "Edit"),
    Key("save", ("Ctrl+S",), "save the labels into the session file", "File"),
    Key("export_csv", ("Ctrl+E",), "export the labels as CSV", "File"),
    Key("import_csv", ("Ctrl+I",), "import labels from CSV (undoable)", "File"),
    Key("help", ("?", "Shift+?", "F1"), "show / hide this help", "File"),
    Key("close_help", ("Esc",), "hide the help", "File"),
)


def help_rows() -> list[tuple[str, str, str]]:
    """(group, keys, what) rows, the ten number keys folded into one row "0-9"."""
    rows: list[tuple[str, str, str]] = []
    for key in KEYS:
        if key.action == "set_label":
            if key.argument == 0:
                rows.append((key.group, "0-9", "label this segment (label ids in the list on the right)"))
            continue
        if key.action == "close_help":
            continue
        shown = [s for s in key.sequences if s != "Shift+?"]  # the same key as ? on most keyboards
        rows.append((key.group, " / ".join(shown), key.help))
    return rows


def help_markdown() -> str:
    """The keys as a Markdown table (for the README)."""
    lines = ["| keys | what |", "|---|---|"]
    lines += [f"| {keys} | {what} |" for _, keys, what in help_rows()]
    return "\n".join(lines)


def help_html() -> str:
    """The keys as two columns of tables (playback and navigation; editing and files)."""
    columns: dict[bool, list[str]] = {False: [], True: []}
    group = None
    for heading, keys, what in help_rows():
        right = heading in ("Edit", "File")
        if heading != group:
            group = heading
            columns[right].append(f"<tr><td colspan=2><br><b>{html.escape(heading)}</b></td></tr>")
        columns[right].append(f"<tr><td style='padding-right:14px'><code>{html.escape(keys)}</code></td>"
                              f"<td>{html.escape(what)}</td></tr>")
    tables = "".join(f"<td valign='top' style='padding-right:40px'><table>{''.join(rows)}</table></td>"
                     for rows in columns.values())
    return ("<h3>hara label: keys</h3><p>Drag the boundaries in the detail strip; click or drag the bars to "
            "seek; the mouse wheel on the detail strip changes its width. Esc closes this help.</p>"
            f"<table><tr>{tables}</tr></table>")
