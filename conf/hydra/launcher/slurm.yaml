# Cluster sweeps: `python -m movgrasp.train -m hydra/launcher=slurm model=lstm,gru seed=0,1,2`.
# Needs hydra-submitit-launcher (installed) and a SLURM head node. Edit partition/gpus.
defaults:
  - submitit_slurm

timeout_min: 60
cpus_per_task: 4
gpus_per_node: 1
tasks_per_node: 1
mem_gb: 16
nodes: 1
partition: null
name: movgrasp
