# The learning benchmark (docs/agent.md "Critic diagnostics and momba-fast", docs/results.md):
# does momba learn better than CAPQL early on? momba (the paper's defaults), momba-fast (the
# same networks and critic, an entropy bonus that fits the support), the in-repo CAPQL preset
# and morl-baselines' CAPQL (momba[baselines]) on the paper's seven tasks, 2 seeds each.
#   momba sweep sweeps/learning.yaml --scale cpu   # 20k steps: fits a few sessions on 2 cores
#   momba report runs/learning-cpu                 # the table and the curves
#   momba report results/learning --reference capql-mb   # the committed results (docs/results.md)
#   momba sweep sweeps/learning.yaml               # 1M steps, SPEC §4 evaluation (a cluster)
name: learning
description: momba, momba-fast, capql and morl-baselines' CAPQL early in training (learning benchmark)
envs:
  - momba/Walker2d-v4
  - momba/Hopper-v4
  - momba/HalfCheetah-v4
  - momba/Ant-v4
  - momba/Swimmer-v4
  - momba/Humanoid-v4
  - momba/Hopper-v3          # 3 objectives
seeds: 2
steps: 1000000
variants:                  # the headline pair first: a partly finished sweep already compares them
  - momba-fast
  - {algo: capql-mb}
  - momba
  - capql
set:                       # SPEC §4: 100 preferences x 5 episodes, every 50k steps
  eval_every: 50000
  eval_prefs: 100
  eval_episodes: 5
resources: {num_cpus: 1, num_gpus: 0}
scales:
  cpu:
    steps: 20000
    set: {eval_every: 5000, eval_prefs: 20, eval_episodes: 2, checkpoint_every: 2500}
    resources: {num_cpus: 2, num_gpus: 0}   # one trial at a time on a 2-core machine
    seeds_per_trial: 1       # what results/learning was made with: digits depend on it
