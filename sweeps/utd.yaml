# UTD scaling (paper App. "Further empirical evaluations", Fig. "UTD scaling"; UTD 8 is
# also the Momba curve of Fig. "GPI-LS comparison"): 1, 2, 4 and 8 updates per step.
name: utd
description: Momba with 1, 2, 4 and 8 gradient updates per environment step (UTD scaling)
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
variants: [momba, utd-2, utd-4, utd-8]
set: {eval_every: 50000, eval_prefs: 100, eval_episodes: 5}
resources: {num_cpus: 1, num_gpus: 0}
scales:
  cpu:
    envs: [momba/Hopper-v4]
    seeds: 1
    steps: 1000
    set: {eval_every: 1000, eval_prefs: 20, eval_episodes: 2, checkpoint_every: 500}
