# The normalisation ablation (paper §5.3, Fig. "normalisation ablation" and its Shapley
# values): all 8 subsets of feature (FN), observation (ON) and weight normalisation (WN),
# aggregated over the seven tasks. `momba` is FN+ON+WN, `no-norm` none of them.
name: norm_ablation
description: all 8 combinations of FN, ON and WN (normalisation ablation, Shapley values)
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
variants: [momba, no-fn, no-on, no-wn, no-fn-on, no-fn-wn, no-on-wn, no-norm]
set: {eval_every: 50000, eval_prefs: 100, eval_episodes: 5}
resources: {num_cpus: 1, num_gpus: 0}
scales:
  cpu:
    envs: [momba/Hopper-v4]
    seeds: 1
    steps: 1500
    set: {eval_every: 1500, eval_prefs: 20, eval_episodes: 2, checkpoint_every: 500}
