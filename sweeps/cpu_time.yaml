# HV per CPU-second (issue 23; docs/report.md "Training time"): momba-fast against
# morl-baselines' CAPQL at equal *training time*, not equal steps, on the learning benchmark's
# three tasks. On a 2-core CPU one momba-fast step costs about ten capql-mb steps, so capql-mb
# gets 100k steps to momba-fast's 20k: about momba-fast's training time for 10k or more
# (metrics.csv's train_s, cumulative training seconds with every evaluation excluded, timed
# the same way for both); the report compares them at the time every seed reached (T0) and at
# the slowest variant's last evaluation (T). Evaluation as in sweeps/learning.yaml --scale cpu.
#   momba sweep sweeps/cpu_time.yaml --scale cpu     # 24 trials, one at a time (2 cores): hours
#   momba report runs/cpu_time-cpu --x train_s --reference capql-mb
#                                   # curves against training time, "HV at equal training time"
#   momba sweep sweeps/cpu_time.yaml                 # the same budgets, SPEC §4 evaluation
# Compare train_s only between runs of one machine under the same load: keep one trial at a
# time (num_cpus 2 on a 2-core machine), as the cpu scale does.
name: cpu_time
description: momba-fast (20k steps), two cheaper momba-fast candidates and capql-mb (100k steps) at equal training time
envs:
  - momba/Walker2d-v4
  - momba/Hopper-v4
  - momba/HalfCheetah-v4
seeds: 2
variants:                  # each variant's own budget: no scale below sets steps
  - {preset: momba-fast, steps: 20000}
  - {algo: capql-mb, steps: 100000}
  # the per-second candidates (issue 23 item 4): the best two of sweeps/cpu_screen.yaml's
  # screen on Hopper-v4 seed 0 (HV at the training time every candidate reached, docs/agent.md
  # "A CPU preset"), each with about capql-mb's training time for its 100k steps
  # momba-fast-w128 won the confirmation and is now the momba-cpu preset (same agent config;
  # kept spelt out here so that the committed results keep their label)
  - {preset: momba-fast, label: momba-fast-w128, set: {agent.critic.width: 128, agent.batch_size: 128}, steps: 60000}
  - {preset: momba-fast, label: momba-fast-w64, set: {agent.critic.width: 64, agent.batch_size: 128}, steps: 100000}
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
