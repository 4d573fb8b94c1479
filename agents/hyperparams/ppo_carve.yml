# The learning recipe of IceCarve-v2 (docs/agents.md "Training"): DAgger from the memoryless tracer (stops) into
# the goal-map policy at the column level, then (n_timesteps > 0) PPO from there. Read by agents/train.py only: the policy is
# named by its import path, which rl-zoo3 does not resolve (agents/hyperparams/ppo.yml is the zoo's entry).
#   python -m agents.train --hyperparams agents/hyperparams/ppo_carve.yml --imitate stops --batched ...
IceCarve-v2:
  n_envs: 16
  n_timesteps: 0
  policy: agents.policies.CarvePolicy
  env_kwargs:
    preset: "column"
    target: "random_train"
    action_mode: "goto"
    horizon: "auto"
  n_steps: 128
  batch_size: 256
  n_epochs: 4
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 1e-4
  clip_range: 0.1
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
