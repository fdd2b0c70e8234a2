# The per-second screen (issue 23 item 4; docs/agent.md "A CPU preset"): candidates that trade
# compute for samples, on one task and seed, each given about the training time of capql-mb's
# 100k steps on a 2-core CPU (bench/presets.py's cost per step sets each budget). The best
# two are then confirmed on the learning benchmark's three tasks at 2 seeds (cpu_time.yaml).
# Only Walker2d, Hopper and HalfCheetah may be tuned on: Ant, Swimmer, Humanoid and
# Hopper-v3 are the check.
#   momba sweep sweeps/cpu_screen.yaml --scale cpu   # 6 trials, one at a time: about 2.5 h
#   momba report runs/cpu_screen-cpu --x train_s --reference capql-mb
# momba-fast, capql-mb, momba-fast-w64 and momba-fast-w128 are cpu_time.yaml's trials on
# Hopper-v4 seed 0 (the same configs): a finished folder of either sweep may be copied into
# the other's root and is skipped there.
name: cpu_screen
description: candidate CPU presets against capql-mb at equal training time (Hopper-v4, seed 0)
envs:
  - momba/Hopper-v4
seeds: 1
variants:                  # each variant's own budget: about equal training time
  - {preset: momba-fast, steps: 20000}
  - {algo: capql-mb, steps: 100000}
  # 0.16x momba-fast's cost per step (bench/presets.py, AVX-512 EPYC)
  - {preset: momba-fast, label: momba-fast-w64, set: {agent.critic.width: 64, agent.batch_size: 128}, steps: 100000}
  # 0.28x
  - {preset: momba-fast, label: momba-fast-w128, set: {agent.critic.width: 128, agent.batch_size: 128}, steps: 60000}
  # momba-fast's networks, one training step every 4 env steps: about 0.26x
  - {preset: momba-fast, label: momba-fast-ue4, set: {agent.update_every: 4}, steps: 80000}
  # momba-fast with bf16 matmul inputs (1.3-1.5x faster per update on AVX-512 BF16): does it
  # learn as well as fp32 at equal steps (20k, against momba-fast), and win per second?
  - {preset: momba-fast, label: momba-fast-bf16, set: {agent.matmul_dtype: bfloat16}, steps: 20000}
set:                       # SPEC §4's 100 preferences x 5 episodes, every 5k steps
  eval_every: 5000
  eval_prefs: 100
  eval_episodes: 5
resources: {num_cpus: 1, num_gpus: 0}
scales:
  cpu:                     # sweeps/learning.yaml's cpu evaluation, grouping and resources
    set: {eval_every: 5000, eval_prefs: 20, eval_episodes: 2, checkpoint_every: 2500}
    resources: {num_cpus: 2, num_gpus: 0}   # one trial at a time on a 2-core machine
    seeds_per_trial: 1
