"""The shared config parser (movgrasp.configs.config_from_mapping)."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from movgrasp.configs import config_from_mapping
from movgrasp.errors import ConfigError


@dataclass
class Inner:
    rate: float = 1.0
    pairs: tuple[tuple[float, float], ...] = ()


@dataclass
class Outer:
    name: str
    count: int = 1
    flag: bool = False
    ratios: tuple[float, ...] = (1.0,)
    sizes: list[int] = field(default_factory=lambda: [1])
    lanes: dict[str, float] = field(default_factory=dict)
    limit: int | None = None
    inner: Inner = field(default_factory=Inner)


def test_defaults_and_conversions():
    cfg = config_from_mapping(Outer, {"name": "a", "ratios": [1, 1.5], "sizes": [2, 3], "lanes": {"A": 1},
                                      "inner": {"rate": 2, "pairs": [[1, 2], [2.0, 1.0]]}}, "x")
    assert cfg == Outer("a", ratios=(1.0, 1.5), sizes=[2, 3], lanes={"A": 1.0}, inner=Inner(2.0, ((1.0, 2.0), (2.0, 1.0))))
    assert type(cfg.ratios) is tuple and type(cfg.sizes) is list and type(cfg.inner.pairs[0]) is tuple
    assert all(type(v) is float for v in (*cfg.ratios, cfg.inner.rate, cfg.lanes["A"], *cfg.inner.pairs[0]))
    assert config_from_mapping(Outer, {"name": "a", "limit": None}, "x").limit is None
    assert config_from_mapping(Outer, {"name": "a", "limit": 3}, "x").limit == 3


@pytest.mark.parametrize(
    "values, match",
    [
        ({"name": "a", "cuont": 2}, r"^x: unknown keys \['cuont'\] \(allowed: name, count,"),
        ({"name": "a", "inner": {"rat": 2}}, r"^x\.inner: unknown keys \['rat'\]"),
        ({}, r"^x\.name: missing"),
        ({"name": "a", "count": True}, r"^x\.count: expected an integer, got True"),
        ({"name": "a", "count": 2.0}, r"^x\.count: expected an integer, got 2\.0"),
        ({"name": "a", "flag": 1}, r"^x\.flag: expected true or false, got 1"),
        ({"name": "a", "inner": {"rate": False}}, r"^x\.inner\.rate: expected a number, got False"),
        ({"name": 3}, r"^x\.name: expected a string, got 3"),
        ({"name": "a", "ratios": 1.5}, r"^x\.ratios: must be a list, got 1\.5"),
        ({"name": "a", "sizes": [1, "2"]}, r"^x\.sizes\[1\]: expected an integer, got '2'"),
        ({"name": "a", "inner": {"pairs": [[1.0]]}}, r"^x\.inner\.pairs\[0\]: must be a list of 2 entries"),
        ({"name": "a", "lanes": {"F": "near"}}, r"^x\.lanes\.F: expected a number, got 'near'"),
        ({"name": "a", "limit": "all"}, r"^x\.limit: expected an integer, got 'all'"),
        ({"name": "a", "inner": 3}, r"^x\.inner: expected a mapping of Inner fields, got 3"),
    ],
)
def test_bad_input_names_the_dotted_key(values, match):
    with pytest.raises(ConfigError, match=match):
        config_from_mapping(Outer, values, "x")


def test_not_a_mapping_and_built_instances():
    with pytest.raises(ConfigError, match=r"^x: expected a mapping of Outer fields, got \[1\]"):
        config_from_mapping(Outer, [1], "x")
    inner = Inner(3.0)
    assert config_from_mapping(Outer, {"name": "a", "inner": inner}, "x").inner is inner
