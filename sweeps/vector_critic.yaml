# Scalarised vs vector critics (paper App. "Vectorized versus scalarized returns",
# Fig. "vector ablations"): each of Simba+CE, Simba+MSE, MLP+CE and MLP+MSE with a
# critic of the scalarised return and with one output per objective.
name: vector_critic
description: scalar vs vector critics for Simba/MLP x CE/MSE (Fig. vector ablations)
envs:
  - momba/Ant-v4
  - momba/HalfCheetah-v4
  - momba/Hopper-v4
  - momba/Hopper-v3
  - momba/Swimmer-v4
  - momba/Walker2d-v4
  - momba/Humanoid-v4
seeds: 10
steps: 1000000
variants:
  - momba
  - momba-vector
  - simba-mse
  - simba-mse-vector
  - mlp-ce
  - mlp-ce-vector
  - mlp-mse
  - mlp-mse-vector
set: {eval_every: 50000, eval_prefs: 100, eval_episodes: 5}
resources: {num_cpus: 1, num_gpus: 0}
scales:
  cpu:
    envs: [momba/Hopper-v4]
    seeds: 1
    steps: 1000
    set: {eval_every: 1000, eval_prefs: 20, eval_episodes: 2, checkpoint_every: 500}
