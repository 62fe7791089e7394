# Lightning Trainer, data-parallel over GPUs and nodes (movgrasp.models.lightning_module.TrainerConfig).
# Sequences are split across processes: the full batch per process is N / (devices x num_nodes).
accelerator: gpu
devices: -1              # every visible GPU on each node
strategy: ddp
num_nodes: 1             # e.g. trainer.num_nodes=4 on a cluster (launch with srun/torchrun)
precision: 32-true
deterministic: true
check_val_every_n_epoch: 1
log_every_n_steps: 1
enable_progress_bar: false
