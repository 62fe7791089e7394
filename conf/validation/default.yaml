# Choosing each run's checkpoint, and then one seed, by closed loop (the `validate` stage, as
# robomimic selects by rollouts): every candidate checkpoint of a run (best, the saved epochs
# from `from_fraction` of training on, last) on the Table I grid with trial seeds apart from
# Table I's, so no choice sees a Table I trial. The most successful candidate becomes
# models/<run>/validated.ckpt, which the evaluate stage loads; the report names the chosen seed
# per (method, model) and gives its Table I beside the pooled one. A chunked run (chunk > 1) then
# chooses the run-time weights of its overlapping predictions (chunk_decay) on the same trials.
seed_base: 200000      # eval.seed_base of the validation trials (Table I uses 100000+)
trials: 2              # trials per (condition, lane) and candidate
from_fraction: 0.6     # saved epochs (train.snapshot_every_n_epochs) from this fraction of the run's epochs on
chunk_decays: [-0.25, -0.5]  # a chunked run's chosen checkpoint also runs at these run-time chunk_decay values; the trained value stays unless one grasps more ([] = keep it)
