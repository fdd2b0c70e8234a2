# Past the trap (docs/results.md, "Past the trap"): do the paper's own defaults catch up once
# their temperature has decayed? At 20k steps the paper's α₀ = 0.2 still keeps 80-100% of the
# critic's target on the top atom (the learning benchmark); log α falls ≈ 1e-4 per update, so
# α reaches ≈ 0.01 only after ≈ 30k updates. momba (the paper's defaults), momba-fast and
# morl-baselines' CAPQL on Hopper, seed 0, 60k steps, evaluated every 10k steps.
#   momba sweep sweeps/past_the_trap.yaml --scale cpu      # ≈ 3 CPU-hours on 2 cores, resumable
#   momba report runs/past_the_trap-cpu --reference capql-mb
name: past_the_trap
description: momba (paper), momba-fast and capql-mb on Hopper to 60k steps (does the paper's alpha catch up?)
envs: [momba/Hopper-v4]
seeds: 1
steps: 60000
variants:
  - momba
  - momba-fast
  - {algo: capql-mb}
set: {eval_every: 10000, eval_prefs: 20, eval_episodes: 2, checkpoint_every: 2500}
resources: {num_cpus: 2, num_gpus: 0}   # one trial at a time on a 2-core machine
seeds_per_trial: 1
scales:
  cpu: {}                                 # the same: the experiment is already CPU-sized
