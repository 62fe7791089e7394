"""`params.yaml` (what `dvc repro` runs) is exactly the composition of `conf/`."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from movgrasp.compose import compose_params
from movgrasp.vocabulary import run_name

ROOT = Path(__file__).resolve().parents[2]


def test_params_yaml_equals_composition_of_conf():
    committed = (ROOT / "params.yaml").read_text(encoding="utf-8")
    assert committed == compose_params(ROOT / "conf"), "params.yaml is stale: run `make params`"


@pytest.mark.parametrize("experiment", sorted(p.stem for p in (ROOT / "conf" / "experiment").glob("*.yaml")))
def test_every_experiment_composes_with_runs(experiment):
    cfg = yaml.safe_load(compose_params(ROOT / "conf", [f"experiment={experiment}"]))
    assert cfg["runs"], f"experiment {experiment} trains nothing"
    for name, run in cfg["runs"].items():
        assert name == run_name(run["method"], run["model"], run["seed"])
        assert run["model"] in cfg["models"]
        assert run["method"] in ("proposed", "conventional")


def test_dvc_yaml_stages_match_runs():
    """Every run becomes one train, one evaluate and one validate stage, every ensemble one ensemble stage,
    chained into report (beside the ceiling)."""
    cfg = yaml.safe_load((ROOT / "params.yaml").read_text())
    out = subprocess.run(
        [str(Path(sys.executable).with_name("dvc")), "stage", "list", "--name-only"],
        cwd=ROOT, capture_output=True, text=True, check=True,
    ).stdout.split()
    expected = {"teach", "augment", "replay", "ceiling", "report"}
    expected |= {f"{stage}@{name}" for stage in ("train", "evaluate", "validate") for name in cfg["runs"]}
    expected |= {f"ensemble@{name}" for name in cfg["ensembles"]}
    assert set(out) == expected


@pytest.mark.parametrize(
    "override, fragment",
    [("no_such_key=1", "no_such_key"), ("experiment=nope", "nope"), ("models@models.lstm=nope", "nope")],
)
def test_bad_overrides_are_one_line_errors(override, fragment):
    proc = subprocess.run(
        [sys.executable, "-m", "movgrasp.compose", "--output", "/dev/null", override],
        cwd=ROOT, capture_output=True, text=True,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0]
