# Choosing among training seeds by closed loop (the `validate` stage, as robomimic selects
# by rollouts): each run's best checkpoint on the Table I grid with trial seeds apart from
# Table I's, so the choice never sees a Table I trial. The report names the chosen seed per
# (method, model) and gives its Table I beside the pooled one.
seed_base: 200000      # eval.seed_base of the validation trials (Table I uses 100000+)
trials: 2              # trials per (condition, lane)
