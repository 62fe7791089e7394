"""Every pipeline stage's `deps` in `dvc.yaml` cover the code the stage runs.

The closure is derived statically with `ast` from `src/movgrasp/<stage>.py` by
`movgrasp.imports.import_closure` (lazy imports, packages' `__init__.py`, computed
`import_module` names and package data included; its docstring says how).
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from movgrasp.imports import PACKAGE, ROOT, import_closure, module_file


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
    assert STAGES == sorted(["teach", "augment", "replay", "train", "evaluate", "validate", "ensemble", "ceiling",
                             "report"])
    for stage in STAGES:
        assert module_file(stage_module(stage)) is not None, stage
    assert stage_module("validate") == f"{PACKAGE}.validate"  # evaluate's code on other trial seeds, per candidate


@pytest.mark.parametrize("stage", STAGES)
def test_stage_deps_cover_its_import_closure(stage):
    module = stage_module(stage)
    closure = import_closure(module)
    assert Path("src", *module.split(".")).with_suffix(".py") in closure
    missing = uncovered(closure, stage_deps()[stage])
    assert not missing, f"dvc.yaml stage {stage!r}: deps do not cover " + ", ".join(map(str, missing))


def test_ensemble_deps_name_every_member_of_every_configured_ensemble():
    """dvc.yaml names members by index (DVC cannot splice a list): each ensemble must have that many."""
    import re

    deps = stage_deps()["ensemble"]
    indexed = sorted(int(m) for d in deps for m in re.findall(r"models/\$\{item\[(\d+)\]\}/validated\.ckpt", d))
    assert indexed == list(range(len(indexed))) and indexed, deps
    spec = _stages()["ensemble"]
    assert [p for p in spec["params"] if p.startswith("runs.")] == [f"runs.${{item[{k}]}}" for k in indexed]
    ensembles = yaml.safe_load((ROOT / "params.yaml").read_text(encoding="utf-8"))["ensembles"]
    assert ensembles, "the paper config has ensembles"
    for name, members in ensembles.items():
        assert len(members) == len(indexed), f"ensembles.{name}: {len(members)} members, dvc.yaml names {len(indexed)}"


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
    for path in ("robot/hardware.py", "robot/hardware_env.py", "robot/realtime.py", "robot/dynamixel/__init__.py",
                 "robot/dynamixel/follower.py"):
        assert Path(f"src/{PACKAGE}/{path}") in evaluate, path
    for path in ("teleop/leader_follower.py", "robot/dynamixel/leader.py"):
        assert Path(f"src/{PACKAGE}/{path}") in teach, path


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
