# The paper's three ablations in miniature (issue 37), on a base that learns within 20k steps:
# momba-cpu (momba-fast's alpha0 0.01, critic width 128, batch 128). The paper's own base,
# `momba` (alpha0 0.2), is still in the critic-saturation trap at 20k steps
# (results/past_the_trap: top-atom mass 0.66 at 10k, HV 0.28x capql-mb at 20k), so an ablation
# of it at this scale would measure the trap, not the component. Every cell below is momba-cpu
# with only what its label says changed:
#   - the 8 subsets of FN/ON/WN (the base momba-cpu has all three on);
#   - the critic 2 x 2, Simba/MLP x CE/MSE, at one matched critic size: the Simba cells keep
#     momba-cpu's 2 x 128 critic, the MLP cells have a 2 x 482 critic (and CAPQL's 2 x 256 MLP
#     actor, as the paper's mlp-* presets). One critic's trainable parameters
#     (momba.training.shapes.parameter_counts, what `momba params` prints; tests/test_sweep.py
#     checks them), CE cells: Simba 296,421 / MLP 294,121 on Walker2d-v4 (-0.8%), Simba
#     297,957 / MLP 299,905 on Ant-v4 (+0.7%); 482 is the MLP width closest on both tasks.
#     The loss changes only the output layer, as in the paper's study (which pairs widths):
#     an MSE critic has 1 output instead of 101 atoms, so Simba+MSE has 283,521 / 285,057 and
#     MLP+MSE 245,821 / 251,605 (Walker2d / Ant);
#   - the vector categorical critic (one head per objective) against the scalar one.
#
# Why one new file instead of the three paper files (norm_ablation.yaml, critic_size.yaml,
# vector_critic.yaml): a sweep's variants name their preset once for every scale, and a
# scale's `set` applies to every variant and wins over the variant's own, so no scale of those
# files can turn each `momba` cell into its momba-cpu twin without clobbering the critic cells'
# widths. They keep the paper's full-size ablations of `momba` (7 tasks, 10 seeds, 1M steps)
# and their smoke-test cpu scales; this file is the miniature, and its full scale is the same
# momba-cpu cells at the paper's protocol.
#
# Sharing with the benchmark: the base's trials (label momba-cpu) have exactly the configs of
# sweeps/benchmark.yaml's momba-cpu trials at --scale cpu, so the same trial ids
# (momba-cpu/momba-<task>/seed_<k>) and, on one CPU, the same digits (tests/test_sweep.py
# compares the configs). Copy the benchmark's finished folders into this sweep's root first and
# the sweep skips them (a folder of another config would fail its trial instead):
#   for t in Walker2d Ant; do for s in 0 1 2; do d=runs/ablations-cpu/momba-cpu/momba-$t-v4
#     mkdir -p $d && cp -a runs/benchmark-cpu/momba-cpu/momba-$t-v4/seed_$s $d/; done; done
# Without them the sweep trains the base itself (6 trials), with the same result.
#   momba sweep sweeps/ablations.yaml --scale cpu          # resumable; one trial at a time
#   python -m momba.experiments.archive runs/ablations-cpu results/ablations
#   momba report results/ablations --reference momba-cpu --plan sweeps/ablations.yaml --scale cpu
# Trials run seed by seed, task by task, the 12 variants of one (task, seed) cell back to back
# (seeds_per_trial 1), so a partly finished sweep has whole cells: after Walker2d seed 0 every
# figure has one seed of one task, after seed 0 both tasks, and each later seed adds to all.
# 72 trials, 66 without the 6 shared ones; momba-fast-w128 (this base) took 270-320 s of
# training for 20k steps in results/cpu_time, so expect very roughly 5-10 min per trial with
# the 100 x 5 evaluations (not measured as this sweep).
name: ablations
description: FN/ON/WN subsets, Simba/MLP x CE/MSE critics and the vector critic on momba-cpu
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
  - momba-cpu                # the base: FN+ON+WN, Simba, CE, scalar (the benchmark's trials)
  # ---- normalisation subsets (Fig. normalisation ablation, Shapley values)
  - {preset: momba-cpu, label: momba-cpu-no-fn, set: {agent.feature_norm: false}}
  - {preset: momba-cpu, label: momba-cpu-no-on, set: {agent.observation_norm: false}}
  - {preset: momba-cpu, label: momba-cpu-no-wn, set: {agent.weight_norm: false}}
  - preset: momba-cpu
    label: momba-cpu-no-fn-on
    set: {agent.feature_norm: false, agent.observation_norm: false}
  - preset: momba-cpu
    label: momba-cpu-no-fn-wn
    set: {agent.feature_norm: false, agent.weight_norm: false}
  - preset: momba-cpu
    label: momba-cpu-no-on-wn
    set: {agent.observation_norm: false, agent.weight_norm: false}
  - preset: momba-cpu
    label: momba-cpu-no-norm
    set: {agent.feature_norm: false, agent.observation_norm: false, agent.weight_norm: false}
  # ---- critic architecture x loss at one critic size (Fig. critic scaling, one width)
  - {preset: momba-cpu, label: momba-cpu-simba-mse, set: {agent.critic_loss: mse}}
  - preset: momba-cpu
    label: momba-cpu-mlp-ce
    set:
      agent.architecture: mlp
      agent.actor: {width: 256, blocks: 2}
      agent.critic.width: 482
  - preset: momba-cpu
    label: momba-cpu-mlp-mse
    set:
      agent.architecture: mlp
      agent.actor: {width: 256, blocks: 2}
      agent.critic.width: 482
      agent.critic_loss: mse
  # ---- vector categorical critic (Fig. vector ablations, Simba + CE)
  - {preset: momba-cpu, label: momba-cpu-vector, set: {agent.critic_output: vector}}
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
