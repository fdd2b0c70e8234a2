# The critic-size study (paper §5.3, Fig. "critic scaling"): {Simba, MLP} x {CE, MSE}
# critics at four widths each (Simba 64-512, MLP 256-2048, paired by parameter count);
# the 16 presets are momba.config.CRITIC_SIZE_GRID (`momba params` prints their sizes).
name: critic_size
description: critic width x architecture x loss (Fig. critic scaling, CRITIC_SIZE_GRID)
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
  # Simba + CE (256 is momba)
  - simba-w64
  - simba-w128
  - momba
  - simba-w512
  # Simba + MSE (256 is simba-mse)
  - simba-mse-w64
  - simba-mse-w128
  - simba-mse
  - simba-mse-w512
  # MLP + CE (1024 is mlp-ce)
  - mlp-w256
  - mlp-w512
  - mlp-ce
  - mlp-w2048
  # MLP + MSE (1024 is mlp-mse)
  - mlp-mse-w256
  - mlp-mse-w512
  - mlp-mse
  - mlp-mse-w2048
set: {eval_every: 50000, eval_prefs: 100, eval_episodes: 5}
resources: {num_cpus: 1, num_gpus: 0}
scales:
  cpu:
    envs: [momba/Hopper-v4]
    seeds: 1
    steps: 1000
    set: {eval_every: 1000, eval_prefs: 20, eval_episodes: 2, checkpoint_every: 500}
