# Lightning Trainer on one GPU (movgrasp.models.lightning_module.TrainerConfig).
accelerator: gpu
devices: 1
strategy: auto
num_nodes: 1
precision: 32-true
deterministic: true      # with seed_everything(workers=True): same config -> same weights
check_val_every_n_epoch: 1
log_every_n_steps: 1
enable_progress_bar: false
