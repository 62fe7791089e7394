"""Generalisation maps of a design-study sweep beside the pipeline's own runs and the ceiling.

The ``generalisation`` task's trials of the sweep's jobs (``<sweep>/<job>/results/<run>/
trials.csv``) and of the same runs in a repro's ``results/`` are pooled over seeds per label,
and drawn with :mod:`movgrasp.analysis.generalisation` (maps, curves, the reading)::

    python studies/beside_maps.py --repro <repro> --sweep <sweep> --label "ratios 1-3" \
        --seeds 0 1 --out reports/figures/ratios_to_3

writes ``<out>_maps.png``, ``<out>_curves.png`` and prints the markdown (reading and counts).
Only the runs of the sweep are compared (the same method, model and seeds in the repro).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd
import yaml

from movgrasp.analysis import generalisation as gen


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repro", type=Path, required=True, help="a dvc repro's folder (results/, conf/)")
    ap.add_argument("--sweep", type=Path, required=True, help="the sweep folder of movgrasp.ablate -m")
    ap.add_argument("--label", required=True, help="what the sweep changes, for the panel titles")
    ap.add_argument("--repro-label", default="paper ratios 1-2")
    ap.add_argument("--taught-rpms", type=float, nargs="+", default=[50.0, 75.0, 100.0])
    ap.add_argument("--threshold", type=float, default=0.5)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()

    sweep = {f.parent.name: pd.read_csv(f) for f in sorted(args.sweep.glob("*/results/*/trials.csv"))}
    if not sweep:
        raise SystemExit(f"{args.sweep}: no <job>/results/<run>/trials.csv")
    needed = [args.repro / "conf" / "world" / "default.yaml", args.repro / "results" / "ceiling" / "trials.csv"]
    needed += [args.repro / "results" / run / "trials.csv" for run in sweep]
    for path in needed:
        if not path.is_file():
            raise SystemExit(f"{path}: missing (the repro's world config, ceiling and the sweep's runs are compared)")
    lanes = yaml.safe_load(needed[0].read_text())["lanes"]
    parts = []
    for run, trials in sweep.items():
        for frame, label in ((pd.read_csv(args.repro / "results" / run / "trials.csv"), args.repro_label), (trials, args.label)):
            rows = gen.task_trials(frame, "generalisation", lanes)
            rows["policy"] = f"{rows['method'].iloc[0]}-{rows['model'].iloc[0]} ({label})"
            parts.append(rows)
    parts.append(gen.task_trials(pd.DataFrame(), "generalisation", lanes,
                                 ceiling=pd.read_csv(args.repro / "results" / "ceiling" / "trials.csv")))
    rows = pd.concat(parts, ignore_index=True)
    order = list(dict.fromkeys(rows["policy"]))
    rows["policy"] = pd.Categorical(rows["policy"], categories=order, ordered=True)
    cells = gen.cell_table(rows).sort_values(["policy", "position_m", "rpm"])
    curves = gen.curve_table(rows).sort_values(["policy", "positions", "rpm"])
    cells["policy"], curves["policy"] = cells["policy"].astype(str), curves["policy"].astype(str)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    gen.plot_maps(cells, args.taught_rpms, f"{args.out}_maps.png")
    gen.plot_curves(curves, args.taught_rpms, args.threshold, 0.95, f"{args.out}_curves.png")
    print(f"runs: {', '.join(sweep)}")
    print(gen.markdown(cells, curves, gen.GeneralisationConfig(threshold=args.threshold), args.taught_rpms))


if __name__ == "__main__":
    main()
