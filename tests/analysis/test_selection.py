"""Choosing a seed by validation trials, and its Table I beside the pooled one."""

import pandas as pd

from movgrasp.analysis.selection import select_seeds, selected_trials, selection_markdown

from .synthetic import trial_rows


def _rows(rates: dict[int, float], method="proposed", model="lstm", base=200000):
    rows = []
    for seed, rate in rates.items():
        rows += [dict(r, trial_seed=r["trial_seed"] + base) for r in trial_rows(method, model, seed, lambda c, l, r=rate: r)]
    return pd.DataFrame(rows)


def test_the_seed_with_most_validation_successes_is_chosen_per_method_and_model():
    validation = pd.concat([_rows({0: 0.25, 1: 0.75, 2: 0.5}), _rows({0: 0.5, 1: 0.5}, method="conventional")])
    selection = select_seeds(validation).set_index(["method", "model", "seed"])
    assert selection.loc[("proposed", "lstm", 1), "selected"]
    assert not selection.loc[("proposed", "lstm", 0), "selected"] and not selection.loc[("proposed", "lstm", 2), "selected"]
    assert selection.loc[("conventional", "lstm", 0), "selected"]  # a tie goes to the lower seed
    assert selection.loc[("proposed", "lstm", 1), "validation_successes"] == 120
    table1 = pd.concat([_rows({0: 1.0, 1: 0.0, 2: 1.0}, base=100000)])
    chosen = selected_trials(table1, select_seeds(validation))
    assert set(chosen["seed"]) == {1} and chosen["success"].sum() == 0  # Table I of the chosen seed, unseen by the choice
    md = selection_markdown(select_seeds(validation))
    assert "| proposed | lstm | 1 | 120/160 | **yes** |" in md


def test_no_validation_trials():
    assert select_seeds(pd.DataFrame()).empty
    assert "validate" in selection_markdown(select_seeds(pd.DataFrame()))


def test_checkpoint_choices_are_read_per_run_and_tabulated(tmp_path):
    from movgrasp.analysis.selection import checkpoint_choices_markdown, read_checkpoint_choices
    from movgrasp.rollout.checkpoint_choice import choose

    files = []
    for run, successes in {"proposed-lstm-s0": [30, 41, 12], "proposed-lstm-s1": [20, 10, 5]}.items():
        scores = choose(pd.DataFrame({"checkpoint": ["best", "epoch-0700", "last"], "chunk_decay": [0.0] * 3,
                                      "epochs": [640, 700, 1000], "successes": successes, "trials": [80] * 3}))
        (tmp_path / run).mkdir()
        scores.to_csv(tmp_path / run / "checkpoints.csv", index=False)
        files.append(tmp_path / run / "checkpoints.csv")
    choices = read_checkpoint_choices(files)
    assert list(choices.loc[choices["chosen"], "checkpoint"]) == ["epoch-0700", "best"]
    md = checkpoint_choices_markdown(choices)
    assert "| proposed-lstm-s0 | best 30/80 (640) · **epoch-0700 41/80 (700)** · last 12/80 (1000) | epoch-0700 |" in md
    assert checkpoint_choices_markdown(read_checkpoint_choices([])) == ""
    decays = choose(pd.DataFrame({"checkpoint": ["best", "last", "best"], "chunk_decay": [0.0, 0.0, -0.5],
                                  "epochs": [640, 1000, 640], "successes": [30, 20, 33], "trials": [80] * 3}), among=[0, 2])
    decays.to_csv(tmp_path / "proposed-lstm-s1" / "checkpoints.csv", index=False)
    md = checkpoint_choices_markdown(read_checkpoint_choices(files))
    assert "| proposed-lstm-s1 | best 30/80 (640) · last 20/80 (1000) · **best @ chunk_decay -0.5 33/80 (640)** | best @ chunk_decay -0.5 |" in md


def test_a_seed_ensemble_is_one_more_candidate_and_a_tie_goes_to_the_single_seed():
    from movgrasp.seed_ensemble import ENSEMBLE_SEED

    validation = pd.concat([_rows({0: 0.25, 1: 0.5, ENSEMBLE_SEED: 0.75}),
                            _rows({0: 0.5, 1: 0.25, ENSEMBLE_SEED: 0.5}, method="conventional")])
    selection = select_seeds(validation).set_index(["method", "model", "seed"])
    assert selection.loc[("proposed", "lstm", ENSEMBLE_SEED), "selected"]
    assert selection["selected"].sum() == 2
    assert selection.loc[("conventional", "lstm", 0), "selected"]  # 80 each: the single seed, not the ensemble
    assert not selection.loc[("conventional", "lstm", ENSEMBLE_SEED), "selected"]
    table1 = _rows({0: 0.0, 1: 0.0, ENSEMBLE_SEED: 1.0}, base=100000)
    chosen = selected_trials(table1, select_seeds(validation))
    assert set(chosen[chosen["method"] == "proposed"]["seed"]) == {ENSEMBLE_SEED}
    assert "| proposed | lstm | ensemble | 120/160 | **yes** |" in selection_markdown(select_seeds(validation))
