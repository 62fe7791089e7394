"""The package's own import graph, derived statically with ``ast`` (nothing is imported).

Two users: ``tests/pipeline/test_dvc_deps.py`` checks that every DVC stage's ``deps``
cover the files the stage may execute (:func:`import_closure`), and ``docs/architecture.md``
shows the graph between the packages (:func:`draw_packages`) and lists import cycles, between
modules and between packages (:func:`package_cycles`)::

    python -m movgrasp.imports                                  # cycles and package edges
    python -m movgrasp.imports --figure docs/import-graph.png   # and the figure

Module-level and function-level (lazy) imports count alike, so the hardware paths that
only import inside a function (evaluate's hardware backend, teach's hardware source) are
followed. Importing a submodule executes its packages' ``__init__.py`` files, so those are
in a closure as well. ``from pkg import name`` reaches ``pkg/name.py`` when that is a
module. ``importlib.import_module`` with a computed name (the lazy ``__getattr__`` of
``teleop`` and ``robot.dynamixel``) reaches every module named by a string literal of that
file, prefixed by the f-string's literal or ``{__name__}.`` head when there is one. Only
``movgrasp.*`` modules are followed. A module that opens
``importlib.resources.files("movgrasp.<pkg>")`` brings in that package's data files (the
``package-data`` of pyproject.toml: the twin's MuJoCo XML).
"""

from __future__ import annotations

import argparse
import ast
import functools
import sys
import tomllib
from pathlib import Path

PACKAGE = "movgrasp"
SRC = Path(__file__).resolve().parents[1]
ROOT = SRC.parent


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


def is_ours(name: str) -> bool:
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
    found = {prefix + s for s in literals if module_file(prefix + s) is not None and is_ours(prefix + s)}
    if not found:
        raise ValueError(f"{module}: cannot resolve the computed import {ast.unparse(arg)}")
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
            and is_ours(node.args[0].value)
        ):
            folder = SRC.joinpath(*node.args[0].value.split("."))
            data = {f for f in package_data_files() if folder in f.parents}
            if not data:
                raise ValueError(f"{path}: opens resources of {node.args[0].value}, which has no package-data")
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
        if not is_ours(name):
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


# --- the graph between modules and between packages --------------------------------------


def modules() -> list[str]:
    """Every module of the package, by dotted name (packages by their ``__init__``)."""
    names = []
    for path in sorted((SRC / PACKAGE).rglob("*.py")):
        parts = path.relative_to(SRC).with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def _resolve(name: str) -> str | None:
    """The module a dotted import name lands in: its longest prefix that is a module of ours."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        prefix = ".".join(parts[:i])
        if is_ours(prefix) and module_file(prefix) is not None:
            return prefix
    return None


def module_edges() -> dict[str, set[str]]:
    """Module -> the modules of ours it imports (anywhere in the file), itself excluded."""
    edges: dict[str, set[str]] = {}
    for module in modules():
        targets = {_resolve(n) for n in imported_names(module, module_file(module))}
        edges[module] = {t for t in targets if t is not None and t != module}
    return edges


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(edges.get(node, ())):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(edges):
        if node not in index:
            visit(node)
    return sorted(found)


#: How the top level of the package groups in the package picture: the pipeline's stage
#: entry points, the tooling that runs them, and the common helpers (errors, io, stage,
#: extras, the package itself); every subpackage is its own group.
STAGES = ("teach", "augment", "replay", "train", "validate", "evaluate", "ensemble", "ceiling", "report", "ablate")
TOOLING = ("compose", "smoke", "parallel_repro", "imports")


def group(module: str) -> str:
    """The package-picture group of a module: its subpackage, ``stages``, ``tooling`` or ``common``."""
    parts = module.split(".")
    if len(parts) > 1 and module_file(".".join(parts[:2])).name == "__init__.py":
        return parts[1]
    top = parts[1] if len(parts) > 1 else ""
    return "stages" if top in STAGES else "tooling" if top in TOOLING else "common"


def package_edges(edges: dict[str, set[str]]) -> dict[str, dict[str, int]]:
    """Group -> group it imports -> how many module imports make that edge."""
    out: dict[str, dict[str, int]] = {}
    for module, targets in edges.items():
        row = out.setdefault(group(module), {})
        for target in targets:
            if group(target) != group(module):
                row[group(target)] = row.get(group(target), 0) + 1
    return out


def package_cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The cycles between the groups of a :func:`package_edges` graph, as :func:`cycles` gives them."""
    nodes = set(graph) | {t for row in graph.values() for t in row}
    return cycles({n: set(graph.get(n, {})) for n in nodes})


def _layers(graph: dict[str, dict[str, int]]) -> dict[str, int]:
    """Layer of each group: 0 for groups that import none of the others, else 1 + the highest
    layer below it; the groups of a cycle share a layer."""
    nodes = set(graph) | {t for row in graph.values() for t in row}
    comps = package_cycles(graph)
    comp_of = {n: tuple(c) for c in comps for n in c}
    layer: dict[str, int] = {}

    def depth(node: str, trail: frozenset) -> int:
        if node in layer:
            return layer[node]
        members = comp_of.get(node, (node,))
        below = {t for m in members for t in graph.get(m, {}) if t not in members}
        value = 1 + max((depth(t, trail | set(members)) for t in below if t not in trail), default=-1)
        for m in members:
            layer[m] = value
        return value

    for node in sorted(nodes):
        depth(node, frozenset())
    return layer


def draw_packages(path: Path) -> None:
    """The group graph as a PNG: one box per group, lower layers imported by higher ones."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    graph = package_edges(module_edges())
    layer = _layers(graph)
    rows: dict[int, list[str]] = {}
    for node in sorted(layer, key=lambda n: (layer[n], n)):
        rows.setdefault(layer[node], []).append(node)
    pos = {}
    for y, names in rows.items():
        for i, name in enumerate(names):
            pos[name] = ((i + 1) / (len(names) + 1), y)
    cyclic = {n for c in package_cycles(graph) for n in c}
    fig, ax = plt.subplots(figsize=(9, 1.4 * (len(rows) + 1)))
    for src, row in graph.items():
        for dst, count in row.items():
            (x0, y0), (x1, y1) = pos[src], pos[dst]
            colour = "tab:red" if src in cyclic and dst in cyclic else "0.55"
            ax.annotate("", xy=(x1, y1), xytext=(x0, y0),
                        arrowprops=dict(arrowstyle="-|>", color=colour, lw=0.6 + 0.25 * min(count, 8),
                                        shrinkA=14, shrinkB=14, connectionstyle="arc3,rad=0.08"))
    for name, (x, y) in pos.items():
        ax.text(x, y, name, ha="center", va="center", fontsize=10,
                bbox=dict(boxstyle="round,pad=0.4", fc="mistyrose" if name in cyclic else "aliceblue",
                          ec="tab:red" if name in cyclic else "steelblue"))
    ax.set_xlim(0, 1)
    ax.set_ylim(-0.6, max(rows) + 0.6)
    ax.axis("off")
    ax.set_title(f"{PACKAGE}: imports between packages (arrow: imports; width: module imports; "
                 "red: packages on a cycle between packages)", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figure", type=Path, help="write the package graph to this PNG")
    args = parser.parse_args(argv)
    edges = module_edges()
    found = cycles(edges)
    print(f"{len(edges)} modules, {sum(map(len, edges.values()))} imports between them")
    print("import cycles:" if found else "import cycles: none")
    for component in found:
        print("  " + " <-> ".join(component))
    graph = package_edges(edges)
    between = package_cycles(graph)
    print("package cycles:" if between else "package cycles: none")
    for component in between:
        print("  " + " <-> ".join(component))
    for src, row in sorted(graph.items()):
        print(f"{src:>10} -> " + ", ".join(f"{dst} ({n})" for dst, n in sorted(row.items())))
    if args.figure:
        draw_packages(args.figure)
        print(f"wrote {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
