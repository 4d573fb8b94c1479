# A Ray Tune sweep of the learning recipe (agents/hyperparams/ppo_carve.yml: DAgger from the memoryless tracer into
# the goal-map policy at the column level) at a short budget per trial: 3 seeds x 3 cloning learning rates, ASHA
# stopping trials whose validation score trails after the second DAgger iteration. agents/sweep.py reads it:
#   python -m agents.sweep --config agents/hyperparams/sweep_carve.yml
kind: train
base_args: [--hyperparams, agents/hyperparams/ppo_carve.yml, --imitate, stops, --batched, --sim-device, cpu,
            --eval-episodes, "3", --checkpoint-freq, "0", --eval-freq, "0", --no-progress-bar]
space:
  imitate_learning_rate: {grid: [3.0e-4, 1.0e-3, 3.0e-3]}
  seed: {grid: [0, 1, 2]}
fixed:
  imitate_iterations: 3
  imitate_episodes: 16
  imitate_epochs: 8
  imitate_n_envs: 8
metric: validation_score
mode: max
# reports: one per DAgger iteration, then the final evaluation's
scheduler: {asha: {max_t: 4, grace_period: 2, reduction_factor: 3}}
resources: {cpu: 1, gpu: 0}
max_failures: 2
