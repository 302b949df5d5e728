"""The layers of src/hara (docs/architecture.md): dependencies point down, and no import circle exists.

The imports are read from the source with ``ast`` (every import statement, also those inside
functions and under ``TYPE_CHECKING``), so a lazy import cannot hide a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SOURCE = Path(__file__).resolve().parents[1] / "src"

#: Parts of hara that sit below evaluation, viz and cli, and may import none of them.
LOWER_PARTS = ("features", "models", "anticipation", "sim", "importers", "recording", "recording_file", "scene",
               "labels", "geometry", "data", "timing", "smoothing", "recognition", "predictions", "yaml_file",
               "capture", "jit")
UPPER_PACKAGES = ("hara.evaluation", "hara.cli", "hara.viz")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SOURCE).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(path): path for path in sorted((SOURCE / "hara").rglob("*.py"))}


def imports_of(path: Path, known: set[str]) -> set[str]:
    """The hara modules a file imports (``from hara.x import y`` counts as hara.x.y where that is a module)."""
    package = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            for alias in node.names:
                submodule = f"{base}.{alias.name}"
                found.add(submodule if submodule in known else base)
    return {name for name in found if name == "hara" or name.startswith("hara.")}


def graph() -> dict[str, set[str]]:
    known = set(modules())
    return {name: imports_of(path, known) - {name} for name, path in modules().items()}


def part_of(module: str) -> str:
    """``hara.models.svm`` -> ``models``; ``hara.scene`` -> ``scene``; ``hara`` -> ``""``."""
    return module.split(".")[1] if module.count(".") else ""


def test_the_reader_finds_imports(tmp_path: Path) -> None:
    edges = graph()
    assert "hara.features.frames" in edges["hara.features.svm"]
    assert "hara.geometry" in edges["hara.anticipation.samplers"]  # from hara import geometry
    assert edges["hara.geometry"] == set()


@pytest.mark.parametrize("part", LOWER_PARTS)
def test_lower_layers_import_no_evaluation_viz_or_cli(part: str) -> None:
    offending = sorted(f"{module} imports {target}" for module, targets in graph().items() if part_of(module) == part
                       for target in targets if target.startswith(UPPER_PACKAGES))
    assert not offending, "\n".join(offending)


def test_geometry_imports_nothing_of_hara() -> None:
    assert graph()["hara.geometry"] == set()


def test_nothing_imports_cli() -> None:
    offending = sorted(f"{m} imports {t}" for m, targets in graph().items() if part_of(m) != "cli"
                       and m != "hara.__main__" for t in targets if t.startswith("hara.cli"))
    assert not offending, "\n".join(offending)


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One import circle as a list of modules (first == last), or None."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for target in sorted(edges.get(node, ())):
            if state.get(target) == 1:
                return stack[stack.index(target):] + [target]
            if target not in state:
                found = visit(target)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for start in sorted(edges):
        if start not in state:
            found = visit(start)
            if found:
                return found
    return None


#: The data model: modules of the package root that every layer may use.
BASE = {"", "errors", "geometry", "scene", "labels", "recording", "recording_file", "recording_checks", "hdf5_files",
        "predictions", "timing", "yaml_file", "json_text", "atomic_files", "resources", "info", "quality",
        "scene_fit", "jit"}
#: What each part may import besides itself (docs/architecture.md); cli and __main__ may import anything.
ALLOWED: dict[str, set[str]] = {
    "geometry": set(),
    **{part: BASE for part in BASE - {"geometry"}},
    "sim": BASE, "importers": BASE, "exporters": BASE,
    "capture": BASE | {"importers"},  # Pupil's camera-frame gaze reaches the world as the importer takes it
    "features": BASE,
    "data": BASE | {"features"},
    "models": BASE | {"features", "data", "smoothing"},  # a model file carries its labels' HMM counts
    "anticipation": BASE | {"features", "data", "models", "smoothing"},
    "smoothing": BASE,
    "recognition": BASE | {"features", "data", "models", "smoothing", "anticipation"},
    "viz": BASE,
    "evaluation": BASE | {"features", "data", "models", "anticipation", "smoothing", "recognition", "viz", "sim"},
    "labeltool": BASE | {"features", "data", "models", "smoothing", "recognition", "viz", "anticipation"},
    "live": BASE | {"features", "data", "models", "anticipation", "smoothing", "recognition", "capture", "viz"},
}


def test_each_part_imports_only_the_layers_below_it() -> None:
    offending = []
    for module, targets in graph().items():
        part = part_of(module)
        if part in ("cli", "__main__"):
            continue
        assert part in ALLOWED, f"{module}: add its part {part!r} to ALLOWED (and docs/architecture.md)"
        for target in targets:
            if part_of(target) != part and part_of(target) not in ALLOWED[part]:
                offending.append(f"{module} imports {target}")
    assert not offending, "\n".join(sorted(offending))


def test_find_cycle_finds_a_circle_and_only_a_circle() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_no_import_circle() -> None:
    cycle = find_cycle(graph())
    assert cycle is None, " -> ".join(cycle or [])
