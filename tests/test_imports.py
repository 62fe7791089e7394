"""`movgrasp.imports`: the static import graph (cycles, groups, the package picture)."""

from __future__ import annotations

import ast

from movgrasp.imports import (
    STAGES, cycles, draw_packages, group, module_edges, module_file, modules, package_cycles, package_edges,
)


def test_cycles_finds_each_strongly_connected_component_once():
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": {"e"}, "e": {"d"}, "f": {"a"}}
    assert cycles(edges) == [["a", "b", "c"], ["d", "e"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_module_edges_resolve_to_modules_of_the_package():
    edges = module_edges()
    assert set(edges) == set(modules())
    assert all(t in edges for targets in edges.values() for t in targets)
    # from-imports of a name resolve to the module that defines it; lazy imports count
    assert "movgrasp.models.runtime" in edges["movgrasp.evaluate"] or "movgrasp.rollout.evaluation" in edges["movgrasp.evaluate"]
    assert "movgrasp.stage" in edges["movgrasp.train"]


def test_groups_and_the_picture(tmp_path):
    assert group("movgrasp") == group("movgrasp.errors") == "common"
    assert group("movgrasp.train") == "stages" and group("movgrasp.smoke") == "tooling"
    assert group("movgrasp.robot.dynamixel.bus") == "robot"
    graph = package_edges(module_edges())
    assert not graph.get("common")  # the common helpers import no other group: the bottom layer
    assert "data" in graph["models"]
    draw_packages(tmp_path / "graph.png")
    assert (tmp_path / "graph.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_package_has_no_module_import_cycle():
    assert cycles(module_edges()) == []


def test_the_packages_import_each_other_without_a_cycle():
    """No package imports one that imports it back, directly or through others, lazily or not
    (docs/architecture.md: each package's paragraph says which packages it may import)."""
    assert package_cycles({"a": {"b": 1}, "b": {"a": 2}, "c": {"a": 1}}) == [["a", "b"]]
    assert package_cycles(package_edges(module_edges())) == []


def test_only_the_stage_modules_import_hydra():
    def imports_hydra(module: str) -> bool:
        for node in ast.walk(ast.parse(module_file(module).read_text(encoding="utf-8"))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n == "hydra" or n.startswith("hydra.") for n in names):
                return True
        return False

    allowed = {f"movgrasp.{name}" for name in (*STAGES, "stage", "compose")}
    found = {m for m in modules() if imports_hydra(m)}
    assert found and found <= allowed, sorted(found - allowed)


def test_no_library_module_shares_a_stage_or_sibling_name():
    """``python -m movgrasp.<stage>`` is the stage; no library module is called the same, and
    no two modules of one package differ only by a plural ``s`` (``policy``/``policies``)."""
    library = [m for m in modules() if m.count(".") > 1]
    assert not [m for m in library if m.rsplit(".", 1)[1] in STAGES]
    names = set(modules())
    assert not [m for m in names if m + "s" in names]
