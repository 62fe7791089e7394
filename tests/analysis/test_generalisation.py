"""The generalisation maps, curves and reading from a small synthetic trials table (exact numbers)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from movgrasp.analysis import generalisation as gen
from movgrasp.analysis.report_config import report_config_from_dict
from movgrasp.analysis.reporting import OUTPUTS, build_report, locate_trials
from movgrasp.analysis.trials import read_trials
from movgrasp.errors import ConfigError, DataFormatError
from movgrasp.vocabulary import position_label, positions_of

from .synthetic import trial_rows, write_trials

LANES_Y = {"A": 0.12, "B": 0.145, "C": 0.17, "D": 0.195, "E": 0.22}
TAUGHT_Y = [LANES_Y[lane] for lane in "ACE"]
RPMS = (30, 50, 70, 90, 110, 130, 150)
POSITIONS = tuple(position_label(0.12 + 0.025 * i) for i in range(5)) + ("0.1575",)
TAUGHT_RPMS = [50.0, 75.0, 100.0]


def rows(method, model, seed, rate, trials=4):
    """Generalisation rows with ``rate(rpm, taught)`` successes per cell, positions by distance."""
    out = trial_rows(method, model, seed, lambda c, lane: rate(float(c[6:]), positions_of(lane, "ACE", TAUGHT_Y) == "taught"),
                     trials_per_cell=trials, task="generalisation", conditions=[f"fixed-{r}" for r in RPMS], lanes=POSITIONS)
    for row in out:
        row["positions"] = positions_of(row["lane"], "ACE", TAUGHT_Y)
    return out


def proposed(rpm, taught):  # taught positions hold up to 130 rpm, untaught ones 50-90 only
    return 1.0 if (40 <= rpm <= 130 if taught else 50 <= rpm <= 90) else 0.0


def conventional(rpm, taught):  # taught 50-110; untaught never reaches 50 %
    return (1.0 if 50 <= rpm <= 110 else 0.0) if taught else 0.25


def frame(records):
    return pd.DataFrame(records)


def test_cells_curves_and_the_rpm_ranges_are_exact():
    trials = frame(rows("proposed", "lstm", 0, proposed) + rows("proposed", "lstm", 1, proposed))
    ceiling = frame(rows("ideal", "ideal", 0, lambda rpm, taught: 1.0 if rpm <= 130 else 0.5))
    task = gen.task_trials(trials, "generalisation", LANES_Y, ceiling)
    cells = gen.cell_table(task)
    assert list(dict.fromkeys(cells["policy"])) == ["proposed-lstm", gen.CEILING_LABEL]
    cell = cells[(cells["policy"] == "proposed-lstm") & (cells["rpm"] == 150) & (cells["position_m"] == 0.17)].iloc[0]
    assert (cell["successes"], cell["trials"], cell["positions"]) == (0, 8, "taught")  # two seeds pooled
    assert set(cells.loc[cells["position_m"] == 0.1575, "positions"]) == {"untaught"}  # 12.5 mm from C
    curves = gen.curve_table(task)
    taught = curves[(curves["policy"] == "proposed-lstm") & (curves["positions"] == "taught")]
    assert list(taught["trials"]) == [3 * 8] * len(RPMS)
    assert gen.success_range(taught, 0.5, TAUGHT_RPMS) == (50.0, 130.0)
    untaught = curves[(curves["policy"] == "proposed-lstm") & (curves["positions"] == "untaught")]
    assert gen.success_range(untaught, 0.5, TAUGHT_RPMS) == (50.0, 90.0)
    ideal = curves[(curves["policy"] == gen.CEILING_LABEL) & (curves["positions"] == "untaught")]
    assert gen.success_range(ideal, 0.5, TAUGHT_RPMS) == (30.0, 150.0)  # 50 % is >= the threshold
    row = curves[(curves["policy"] == "proposed-lstm") & (curves["rpm"] == 150) & (curves["positions"] == "taught")].iloc[0]
    assert row["ci_low"] == 0.0 and row["ci_high"] == pytest.approx(0.1380, abs=1e-4)  # Wilson 0/24


def test_success_range_prefers_the_run_over_the_taught_speeds():
    curve = pd.DataFrame({"rpm": [30, 50, 70, 90, 110, 130, 150], "success_rate": [1, 0, 1, 1, 1, 0, 1]})
    assert gen.success_range(curve, 0.5, TAUGHT_RPMS) == (70, 110)
    assert gen.success_range(curve.assign(success_rate=0.0), 0.5, TAUGHT_RPMS) is None


def test_reading_states_each_methods_range_against_the_taught_one():
    trials = frame(rows("proposed", "lstm", 0, proposed) + rows("conventional", "lstm", 0, conventional))
    curves = gen.curve_table(gen.task_trials(trials, "generalisation", LANES_Y))
    lines = gen.reading_lines(curves, 0.5, TAUGHT_RPMS)
    assert lines[0].startswith("**proposed-lstm**: success ≥ 50 % at taught positions 50–130 rpm (30 rpm past it)")
    assert "at untaught positions 50–90 rpm (ending 10 rpm short of its fast end)" in lines[0]
    assert lines[1].startswith("**conventional-lstm**: success ≥ 50 % at taught positions 50–110 rpm (10 rpm past it)")
    assert "at untaught positions at no tested speed, 25 % of 84 trials overall" in lines[1]
    assert "(taught 50–100 rpm, tested 30–150 rpm)" in lines[1]


def test_figures_are_drawn(tmp_path):
    trials = frame(rows("proposed", "lstm", 0, proposed) + rows("conventional", "lstm", 0, conventional))
    ceiling = frame(rows("ideal", "ideal", 0, lambda rpm, taught: 1.0))
    task = gen.task_trials(trials, "generalisation", LANES_Y, ceiling)
    gen.plot_maps(gen.cell_table(task), TAUGHT_RPMS, tmp_path / "maps.png", dpi=60)
    gen.plot_curves(gen.curve_table(task), TAUGHT_RPMS, 0.5, 0.95, tmp_path / "curves.png", dpi=60)
    for name in ("maps.png", "curves.png"):
        with Image.open(tmp_path / name) as image:
            assert image.size[0] > 3 * image.size[1] / 2  # three panels side by side


def test_report_section_beside_the_ceiling(tmp_path):
    results = tmp_path / "results"
    write_trials(results / "proposed-lstm-s0" / "trials.csv",
                 trial_rows("proposed", "lstm", 0, lambda c, lane: 1.0) + rows("proposed", "lstm", 0, proposed))
    write_trials(results / "ceiling" / "trials.csv", rows("ideal", "ideal", 0, lambda rpm, taught: 1.0, trials=2))
    paths = {"results": str(results), "models": str(tmp_path / "models"), "raw": str(tmp_path / "raw"),
             "reports": str(tmp_path / "reports")}
    cfg = report_config_from_dict({"pca": {"enabled": False}}, paths, lanes_y=LANES_Y, taught_rpms=TAUGHT_RPMS)
    assert locate_trials(cfg) == [results / "proposed-lstm-s0" / "trials.csv"]  # the ceiling is not a run
    build_report(cfg)
    reports = tmp_path / "reports"
    for rel in OUTPUTS:
        assert (reports / rel).is_file(), rel
    text = (reports / "report.md").read_text()
    assert "## Beyond Table I: success over continuous speed and position" in text
    assert "**proposed-lstm**: success ≥ 50 % at taught positions 50–130 rpm" in text
    assert f"**{gen.CEILING_LABEL}**: success ≥ 50 % at taught positions 30–150 rpm" in text
    assert "figures/generalisation_maps.png" in text
    cells = pd.read_csv(reports / "tables" / "generalisation_cells.csv")
    assert cells.groupby("policy")["trials"].sum().to_dict() == {"proposed-lstm": 4 * 42, gen.CEILING_LABEL: 2 * 42}
    table = pd.read_csv(reports / "tables" / "table1.csv")
    assert int(table["trials"].sum()) == 8 * 5 * 4  # Table I reads its own task only


def test_positions_in_metres_are_checked_against_the_lanes(tmp_path):
    records = rows("proposed", "lstm", 0, proposed, trials=1)
    path = write_trials(tmp_path / "trials.csv", records)
    assert set(read_trials(path, lanes_y=LANES_Y)["lane"]) == set(POSITIONS)
    wrong = [dict(r, positions="taught") if r["lane"] == "0.1575" else r for r in records]
    with pytest.raises(DataFormatError, match=r"lane '0.1575' is 'untaught'"):
        read_trials(write_trials(tmp_path / "wrong.csv", wrong), lanes_y=LANES_Y)
    bad = [dict(records[0], lane="0.15750")] + records[1:]
    with pytest.raises(DataFormatError, match=r"column 'lane' has unknown value '0.15750'"):
        read_trials(write_trials(tmp_path / "bad.csv", bad), lanes_y=LANES_Y)


def test_bad_generalisation_config_names_the_key():
    with pytest.raises(ConfigError, match=r"report.generalisation.threshold"):
        build_report(report_config_from_dict({"generalisation": {"threshold": 1.5}}, {}))
    with pytest.raises(ConfigError, match=r"report.lanes_y: set from the composed config"):
        report_config_from_dict({"lanes_y": {"A": 0.1}}, {}, lanes_y=LANES_Y)


def test_a_range_of_one_speed_reads_as_that_speed_alone():
    taught, tested = (50.0, 100.0), (30.0, 150.0)
    assert gen._range_text((40.0, 40.0), taught, tested) == "only at 40 rpm (10 rpm below the taught range)"
    assert gen._range_text((80.0, 80.0), taught, tested) == "only at 80 rpm (inside the taught range)"
    assert gen._range_text((120.0, 120.0), taught, tested) == "only at 120 rpm (20 rpm past the taught range)"
    assert gen._range_text((50.0, 100.0), taught, tested) == "50–100 rpm (the taught range exactly)"
