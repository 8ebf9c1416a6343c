"""The architecture: one stage per package, and no stage imports a later one."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "fapcodec"

# Each stage of the data flow and the stages it builds on; a stage may import those and,
# through them, every stage below. docs/STRUCTURE.md draws the same graph.
BUILDS_ON: dict[str, set[str]] = {
    "base": set(),  # errors, files, the parameter tables, the camera, PSNR
    "video": {"base"},
    "parameter_files": {"base"},
    "coding": {"base"},
    "model": {"base"},
    "scene": {"model"},
    "render": {"scene", "video"},
    "landmarks": {"video"},
    "analysis": {"render", "landmarks"},
    "pipeline": {"analysis", "coding", "parameter_files"},
    "evaluation": {"pipeline"},
}


def below(stage: str) -> set[str]:
    """Every stage ``stage`` builds on, directly or through others."""
    lower, todo = set(), list(BUILDS_ON[stage])
    while todo:
        each = todo.pop()
        if each not in lower:
            lower.add(each)
            todo += BUILDS_ON[each]
    return lower


STAGES = {stage: below(stage) for stage in BUILDS_ON}
MODULE_STAGES = {
    "errors": "base",
    "fileio": "base",
    "params": "base",
    "camera": "base",
    "quality": "base",
    "fapfile": "parameter_files",
    "synthesis": "parameter_files",
    "scene": "scene",
    "facial_area": "evaluation",
    "reporting": "evaluation",
    "_models": "model",
}


def stage_of(module: str) -> str:
    """The stage of a dotted module name inside fapcodec (``fapcodec.coding.stream``)."""
    parts = module.split(".")
    assert parts[0] == "fapcodec", module
    if len(parts) == 1:
        return "base"
    name = parts[1]
    return MODULE_STAGES.get(name, name)


def module_name(path: Path) -> str:
    relative = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(relative.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every fapcodec import in ``path``, function-local ones included."""
    tree = ast.parse(path.read_text())
    here = module_name(path).split(".")
    package = here if path.name == "__init__.py" else here[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                name = ".".join([*base, *([node.module] if node.module else [])])
            else:
                name = node.module or ""
            found.append((node.lineno, name))
    return [(line, name) for line, name in found if name.split(".")[0] == "fapcodec"]


SOURCES = sorted(PACKAGE.rglob("*.py"))


def test_every_package_is_a_stage():
    for path in SOURCES:
        assert stage_of(module_name(path)) in STAGES, path


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_stage_imports_a_later_one(path):
    stage = stage_of(module_name(path))
    wrong = [
        f"line {line}: {name} ({stage_of(name)})"
        for line, name in imported_modules(path)
        if stage_of(name) != stage and stage_of(name) not in STAGES[stage]
    ]
    assert not wrong, f"{stage} may not import: " + "; ".join(wrong)


def test_the_stages_form_no_cycle():
    done: set[str] = set()

    def visit(stage: str, path: tuple[str, ...]) -> None:
        assert stage not in path, " -> ".join([*path, stage])
        if stage not in done:
            for lower in BUILDS_ON[stage]:
                visit(lower, (*path, stage))
            done.add(stage)

    for stage in BUILDS_ON:
        visit(stage, ())


def test_the_structure_document_names_every_module():
    root = PACKAGE.parent
    text = (root / "docs" / "STRUCTURE.md").read_text()
    sources = [*PACKAGE.rglob("*.py"), *(root / "cli").glob("*.py")]
    sources += (root / "benchmarks").glob("*.py")
    named = {str(p.relative_to(root)) for p in sources if p.name != "__init__.py"}
    missing = sorted(n for n in named if f"`{n}`" not in text)
    assert not missing, f"docs/STRUCTURE.md has no line for {missing}"
