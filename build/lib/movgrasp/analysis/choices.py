"""Which training choices are the paper's and which are this project's, for the report.

The paper config is the composition of ``conf/`` without a design (``design=paper``): the
defaults of each config group. This project's departures are the keys of one design
file (``conf/design/project.yaml``). Both are read as plain YAML (``yaml.safe_load``,
anchors resolved), never composed: the library does not import Hydra.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from movgrasp.errors import DataFormatError

#: The group default each top-level key of a design file overrides (``{name}``: a model).
GROUP_FILES = {"train": "train/default.yaml", "augment": "augment/default.yaml", "models": "models/{name}.yaml"}


def _load(path: Path) -> Any:
    import yaml

    try:
        return yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataFormatError(f"{path}: no such file") from None
    except yaml.YAMLError as exc:
        raise DataFormatError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None


def _departures(design: Any, paper: Any, key: str, path: Path) -> list[tuple[str, Any, Any]]:
    if isinstance(design, Mapping):
        if not isinstance(paper, Mapping):
            raise DataFormatError(f"{path}: key '{key}' is a mapping where the paper config has {paper!r}")
        rows = []
        for name, value in design.items():
            if name not in paper:
                raise DataFormatError(f"{path}: key '{key}.{name}' has no value in the paper config")
            rows += _departures(value, paper[name], f"{key}.{name}", path)
        return rows
    return [] if design == paper else [(key, paper, design)]


def design_departures(design_file: str | Path) -> list[dict[str, Any]]:
    """Rows ``{key, paper, project}``: each value the design file sets that differs from the paper config.

    The paper's value of ``train.*`` comes from ``<conf>/train/default.yaml``, of ``augment.*``
    from ``<conf>/augment/default.yaml``, of ``models.<m>.*`` from ``<conf>/models/<m>.yaml`` (``<conf>`` is the folder above the
    design file's). Rows equal across models are merged: ``models.{lstm,gru}.…``.
    """
    path = Path(design_file)
    conf = path.resolve().parent.parent
    design = _load(path) or {}
    if not isinstance(design, Mapping):
        raise DataFormatError(f"{path}: expected a mapping of config groups, got {type(design).__name__}")
    rows: list[tuple[str, Any, Any]] = []
    for group, values in design.items():
        if group not in GROUP_FILES:
            raise DataFormatError(f"{path}: key '{group}': no paper default is known (allowed: {', '.join(GROUP_FILES)})")
        if group == "models":
            for name, model in (values or {}).items():
                rows += _departures(model, _load(conf / GROUP_FILES[group].format(name=name)), f"models.{name}", path)
        else:
            rows += _departures(values, _load(conf / GROUP_FILES[group]), group, path)
    out: list[dict[str, Any]] = []
    models: dict[tuple[str, str, str], dict[str, Any]] = {}  # (setting, paper, project) -> row
    for key, paper, project in rows:
        group, *rest = key.split(".")
        if group != "models":
            out.append({"key": key, "paper": paper, "project": project})
            continue
        row = models.setdefault((".".join(rest[1:]), repr(paper), repr(project)),
                                {"names": [], "setting": ".".join(rest[1:]), "paper": paper, "project": project})
        row["names"].append(rest[0])
        if len(row["names"]) == 1:
            out.append(row)
    for row in out:
        if "names" in row:
            names = row.pop("names")
            row["key"] = f"models.{names[0] if len(names) == 1 else '{' + ','.join(names) + '}'}.{row.pop('setting')}"
    return [{"key": r["key"], "paper": r["paper"], "project": r["project"]} for r in out]


def departures_markdown(rows: list[dict[str, Any]], design_file: str | Path) -> str:
    """The report's table of choices: the paper config's value beside this project's."""
    if not rows:
        return f"The pipeline trains as the paper config does: `{design_file}` changes nothing.\n"
    lines = [
        f"Every other setting is the paper config's (`design=paper`: the defaults of `conf/`, the "
        f"paper's values where it gives them). These are this project's, from `{design_file}` "
        "(why each: the comments there and `reports/ablations.md`; an experiment in `conf/experiment/` may override them again):",
        "",
        "| setting | paper config | this project |",
        "|---|---|---|",
    ]
    lines += [f"| `{r['key']}` | {r['paper']} | {r['project']} |" for r in rows]
    return "\n".join(lines) + "\n"
