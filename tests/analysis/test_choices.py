"""The report's list of this project's departures from the paper config."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from movgrasp.analysis.choices import departures_markdown, design_departures
from movgrasp.errors import DataFormatError

CONF = Path(__file__).resolve().parents[2] / "conf"


def _select(cfg: dict, key: str):
    for part in key.split("."):
        cfg = cfg[part]
    return cfg


def _keys(row_key: str) -> list[str]:
    if "{" not in row_key:
        return [row_key]
    head, rest = row_key.split("{", 1)
    names, tail = rest.split("}", 1)
    return [f"{head}{name}{tail}" for name in names.split(",")]


def test_departures_are_what_composing_each_design_gives():
    """Every row's two values are the composed config's with design=paper and design=project."""
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        paper = OmegaConf.to_container(compose("config", overrides=["design=paper"]), resolve=True)
        project = OmegaConf.to_container(compose("config", overrides=["design=project"]), resolve=True)
    rows = design_departures(CONF / "design" / "project.yaml")
    assert rows, "the adopted design departs from the paper config"
    listed = set()
    for row in rows:
        for key in _keys(row["key"]):
            assert _select(paper, key) == row["paper"], key
            assert _select(project, key) == row["project"], key
            listed.add(key)
    for group in ("train", "augment", "models"):  # nothing else differs between the two compositions
        def leaves(d, prefix):
            for k, v in d.items():
                yield from leaves(v, f"{prefix}.{k}") if isinstance(v, dict) else [(f"{prefix}.{k}", v)]
        differing = {k for (k, v) in leaves(project[group], group) if _select(paper, k) != v}
        assert differing == {k for k in listed if k.startswith(group + ".")}
    assert design_departures(CONF / "design" / "paper.yaml") == []
    assert "changes nothing" in departures_markdown([], "conf/design/paper.yaml")
    text = departures_markdown(rows, "conf/design/project.yaml")
    assert "| `train.pretrain.steps` | 0 | 300 |" in text
    assert "| `augment.joint_timing` | kept_step | after_previous_command |" in text


def _design(tmp_path: Path, text: str) -> Path:
    (tmp_path / "design").mkdir()
    for group in ("train", "models"):
        (tmp_path / group).mkdir()
    (tmp_path / "train" / "default.yaml").write_text("max_epochs: 600\npretrain:\n  steps: 0\n")
    (tmp_path / "models" / "lstm.yaml").write_text("hidden_dim: 50\n")
    path = tmp_path / "design" / "x.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "text,message",
    [
        ("train:\n  max_epoch: 3\n", r"x.yaml: key 'train.max_epoch' has no value in the paper config"),
        ("world:\n  fps: 5\n", r"x.yaml: key 'world': no paper default is known"),
        ("models:\n  gru:\n    hidden_dim: 3\n", r"models/gru.yaml: no such file"),
        ("train:\n  max_epochs: {a: 1}\n", r"key 'train.max_epochs' is a mapping"),
        ("train: [1, 2\n", r"x.yaml: not valid YAML"),
    ],
)
def test_a_bad_design_file_names_the_file_and_key(tmp_path, text, message):
    with pytest.raises(DataFormatError, match=message):
        design_departures(_design(tmp_path, text))
