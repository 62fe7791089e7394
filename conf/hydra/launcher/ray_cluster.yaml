# Sweeps on a running Ray cluster (hydra-ray-launcher, `make setup` installs it):
#   ray start --head                      # on the head node; `ray start --address=<head>:6379` on the others
#   python -m movgrasp.ablate -m hydra/launcher=ray_cluster experiment=ablation seed=0,1,2
# One job per Ray task (1 CPU each: training pins one torch thread). `hydra/launcher=ray`
# alone starts a private one-machine Ray instead. Ray >= 2.61 authenticates clusters with a
# token: `ray get-auth-token --generate` before `ray start`, the token file on every node.
defaults:
  - ray

ray:
  init:
    address: auto            # the cluster this machine belongs to; or <head>:<port>
    # the cluster's own object store: hydra-ray-launcher 1.2.2 otherwise asks for 75 MB,
    # which ray.init refuses when it joins an existing cluster
    object_store_memory: null
