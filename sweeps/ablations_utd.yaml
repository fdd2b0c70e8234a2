# UTD scaling in miniature (issue 37, deliverable 4; paper App. "Further empirical evaluations",
# Fig. "UTD scaling"), on the base of sweeps/ablations.yaml, momba-cpu, for the same reason: the
# paper's own base (`momba`, alpha0 0.2) is still in the critic-saturation trap at 20k steps,
# so a UTD study of it at this scale would measure the trap. Cells: momba-cpu at UTD 1 (the
# base), 2 and 4; each changes only agent.utd (tests/test_sweep.py checks it). UTD 8 is left
# out on 2 cores (issue 37 puts it out of scope); the cost per trial at each UTD is measured
# by the sweep itself (train_s in each run's metrics.csv).
# sweeps/utd.yaml keeps the paper's full-size study of `momba` (UTD 1, 2, 4, 8).
#
# A file of its own rather than more cells in sweeps/ablations.yaml: that file's --plan
# decides the normalisation and critic findings once its 72 trials are in, and UTD cells
# there would hold those back by 12 trials of the longest kind.
#
# Sharing: the base's trials (label momba-cpu) are the benchmark's momba-cpu trials, config
# for config (tests/test_sweep.py), as in sweeps/ablations.yaml; copy them in first:
#   for t in Walker2d Ant; do for s in 0 1 2; do d=runs/ablations_utd-cpu/momba-cpu/momba-$t-v4
#     mkdir -p $d && cp -a runs/benchmark-cpu/momba-cpu/momba-$t-v4/seed_$s $d/; done; done
#   momba sweep sweeps/ablations_utd.yaml --scale cpu     # resumable; one trial at a time
#   python -m momba.experiments.archive runs/ablations_utd-cpu results/ablations_utd
#   momba report results/ablations_utd --reference momba-cpu
# The report lists the UTD cells in its "Ablation cells" table (family "other": a change to
# an agent field that is neither a normalisation nor the critic).
name: ablations_utd
description: momba-cpu with 1, 2 and 4 gradient updates per environment step (UTD scaling)
envs:
  - momba/Walker2d-v4
  - momba/Ant-v4
  - momba/HalfCheetah-v4
  - momba/Hopper-v4
  - momba/Hopper-v3
  - momba/Swimmer-v4
  - momba/Humanoid-v4
seeds: 10
steps: 1000000
variants:
  - momba-cpu                # the base: UTD 1 (the benchmark's trials)
  - {preset: momba-cpu, label: momba-cpu-utd-2, set: {agent.utd: 2}}
  - {preset: momba-cpu, label: momba-cpu-utd-4, set: {agent.utd: 4}}
set:                         # SPEC §4: 100 preferences x 5 episodes
  eval_every: 50000
  eval_prefs: 100
  eval_episodes: 5
resources: {num_cpus: 1, num_gpus: 0}
scales:
  cpu:
    envs: [momba/Walker2d-v4, momba/Ant-v4]
    seeds: 3
    steps: 20000
    set: {eval_every: 5000, checkpoint_every: 2500}
    resources: {num_cpus: 2, num_gpus: 0}   # one trial at a time on a 2-core machine
    seeds_per_trial: 1       # each trial alone: the benchmark's grouping, so shared digits
