"""Every pipeline stage's `deps` in `dvc.yaml` cover the code the stage runs.

The closure is derived statically with `ast` from `src/movgrasp/<stage>.py`: module-level
and function-level (lazy) imports alike, so the hardware paths that only import inside a
function (evaluate's hardware backend, teach's hardware source) count too. Importing a
submodule executes its packages' `__init__.py` files (and `python -m movgrasp.<stage>`
executes `movgrasp/__init__.py`), so those are in the closure as well. `from pkg import
name` reaches `pkg/name.py` when that is a module. `importlib.import_module` with a
computed name (the lazy `__getattr__` of `teleop` and `robot.dynamixel`) reaches every
module named by a string literal of that file, prefixed by the f-string's literal or
`{__name__}.` head when there is one. Only `movgrasp.*` modules are followed. A module
that opens `importlib.resources.files("movgrasp.<pkg>")` brings in that package's data
files (the `package-data` of pyproject.toml: the twin's MuJoCo XML).
"""

from __future__ import annotations

import ast
import functools
import tomllib
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"
PACKAGE = "movgrasp"


def module_file(name: str) -> Path | None:
    """The file Python executes for module ``name`` under ``src/``, or None if there is none."""
    if not all(part.isidentifier() for part in name.split(".")):
        return None
    base = SRC.joinpath(*name.split("."))
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    return None


def _is_ours(name: str) -> bool:
    return name == PACKAGE or name.startswith(PACKAGE + ".")


def _is_import_module(func: ast.expr) -> bool:
    return (isinstance(func, ast.Name) and func.id == "import_module") or (
        isinstance(func, ast.Attribute) and func.attr == "import_module"
    )


def _dynamic_candidates(arg: ast.expr, module: str, literals: set[str]) -> set[str]:
    """Modules a computed ``import_module(arg)`` can reach: literal names of the file, with a prefix."""
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return {arg.value}
    prefix = ""
    if isinstance(arg, ast.JoinedStr):
        for part in arg.values:
            if isinstance(part, ast.Constant):
                prefix += part.value
            elif isinstance(part.value, ast.Name) and part.value.id == "__name__":
                prefix += module
            else:
                break
    found = {prefix + s for s in literals if module_file(prefix + s) is not None and _is_ours(prefix + s)}
    if not found:
        raise AssertionError(f"{module}: cannot resolve the computed import {ast.unparse(arg)}")
    return found


@functools.cache
def _parse(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


@functools.cache
def package_data_files() -> tuple[Path, ...]:
    """Every file the ``package-data`` globs of pyproject.toml name (absolute paths)."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    globs = config.get("tool", {}).get("setuptools", {}).get("package-data", {})
    base = {name: SRC.joinpath(*name.split(".")) for name in globs}
    return tuple(sorted(f for name, patterns in globs.items() for p in patterns for f in base[name].glob(p)))


def resource_files(path: Path) -> set[Path]:
    """Package data the module opens with ``resources.files("<literal package>")``."""
    found: set[Path] = set()
    for node in ast.walk(_parse(path)):
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, (ast.Attribute, ast.Name))
            and getattr(node.func, "attr", getattr(node.func, "id", None)) == "files"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
            and _is_ours(node.args[0].value)
        ):
            folder = SRC.joinpath(*node.args[0].value.split("."))
            data = {f for f in package_data_files() if folder in f.parents}
            assert data, f"{path}: opens resources of {node.args[0].value}, which has no package-data"
            found |= data
    return found


def imported_names(module: str, path: Path) -> set[str]:
    """Every dotted name ``module`` may import, anywhere in the file (some are attributes, not modules)."""
    tree = _parse(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    literals = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)}
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - (node.level - 1)]
                base = ".".join(parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names if alias.name != "*")
        elif isinstance(node, ast.Call) and _is_import_module(node.func) and node.args:
            names |= _dynamic_candidates(node.args[0], module, literals)
    return names


def import_closure(entry: str) -> set[Path]:
    """The files, relative to the repository root, that running module ``entry`` may execute or open."""
    seen: set[str] = set()
    data: set[Path] = set()
    todo = [entry]
    while todo:
        name = todo.pop()
        if not _is_ours(name):
            continue
        parts = name.split(".")
        # Importing a.b.c executes a/__init__.py, a/b/__init__.py, then c.
        for i in range(1, len(parts) + 1):
            prefix = ".".join(parts[:i])
            if prefix in seen or module_file(prefix) is None:
                continue
            seen.add(prefix)
            todo.extend(imported_names(prefix, module_file(prefix)))
            data |= resource_files(module_file(prefix))
    return {f.relative_to(ROOT) for f in data | {module_file(m) for m in seen}}


def uncovered(closure: set[Path], deps: list[str]) -> list[Path]:
    """Files of ``closure`` that no dep names: a dep covers itself and, if a folder, all under it."""
    dep_paths = [Path(d.rstrip("/")) for d in deps if "${" not in d]
    return sorted(f for f in closure if not any(f == d or d in f.parents for d in dep_paths))


def _stages() -> dict[str, dict]:
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text(encoding="utf-8"))["stages"]
    return {name: spec["do"] if "foreach" in spec else spec for name, spec in stages.items()}


def stage_deps() -> dict[str, list[str]]:
    """Stage name -> deps from dvc.yaml (``foreach`` stages keep theirs under ``do``)."""
    return {name: spec.get("deps", []) for name, spec in _stages().items()}


def stage_module(stage: str) -> str:
    """The module a stage's command runs (``python -m movgrasp.<module> ...``)."""
    words = str(_stages()[stage]["cmd"]).split()
    return words[words.index("-m") + 1]


STAGES = sorted(stage_deps())


def test_every_stage_has_an_entry_point():
    assert STAGES == sorted(["teach", "augment", "replay", "train", "evaluate", "validate", "report"])
    for stage in STAGES:
        assert module_file(stage_module(stage)) is not None, stage
    assert stage_module("validate") == f"{PACKAGE}.evaluate"  # the evaluate stage on other trial seeds


@pytest.mark.parametrize("stage", STAGES)
def test_stage_deps_cover_its_import_closure(stage):
    module = stage_module(stage)
    closure = import_closure(module)
    assert Path("src", *module.split(".")).with_suffix(".py") in closure
    missing = uncovered(closure, stage_deps()[stage])
    assert not missing, f"dvc.yaml stage {stage!r}: deps do not cover " + ", ".join(map(str, missing))


def test_every_code_dep_exists():
    """A code dep that names nothing covers nothing (typo or moved file)."""
    for stage, deps in stage_deps().items():
        for dep in deps:
            if dep.startswith("src/"):
                assert (ROOT / dep).exists(), f"dvc.yaml stage {stage!r}: dep {dep} does not exist"


def test_closure_follows_lazy_hardware_imports():
    """Function-level imports count: evaluate's and teach's hardware paths are in their closures."""
    evaluate = import_closure(f"{PACKAGE}.evaluate")
    teach = import_closure(f"{PACKAGE}.teach")
    for path in ("robot/hardware_env.py", "robot/dynamixel/__init__.py", "robot/dynamixel/follower.py"):
        assert Path(f"src/{PACKAGE}/{path}") in evaluate, path
    assert Path(f"src/{PACKAGE}/teleop/leader_follower.py") in teach


def test_checker_reports_a_missing_file():
    """The check can fail: the real evaluate closure against its deps less one file it needs."""
    closure = import_closure(f"{PACKAGE}.evaluate")
    target = Path(f"src/{PACKAGE}/robot/hardware_env.py")
    assert target in closure
    exact = sorted(str(f) for f in closure)
    assert uncovered(closure, exact) == []
    assert uncovered(closure, [f for f in exact if f != str(target)]) == [target]
    # A folder dep covers what is under it, and only that.
    folder = f"src/{PACKAGE}/robot"
    assert target not in uncovered(closure, [folder])
    assert target in uncovered(closure, [f"src/{PACKAGE}/rob"])
