# Lightning Trainer on the CPU (movgrasp.models.lightning_module.TrainerConfig).
accelerator: cpu
devices: 1               # processes; >1 with strategy ddp runs the multi-process path on CPU
strategy: auto
num_nodes: 1
precision: 32-true
deterministic: true      # with seed_everything(workers=True): same config -> same weights
check_val_every_n_epoch: 1
log_every_n_steps: 1
enable_progress_bar: false
