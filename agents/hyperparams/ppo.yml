# PPO hyperparameters for IceCarve-v2, in rl-baselines3-zoo's format (one entry per env id): plain PPO from
# scratch at the column level over the training targets, with the CNN features extractor.
#   python -m agents.train --algo ppo --batched            (reads this entry; CLI flags override it)
#   python -m rl_zoo3.train --algo ppo --env IceCarve-v2 --gym-packages icecarve_env \
#       --conf-file agents/hyperparams/ppo.yml
# env_kwargs go to gym.make (horizon: the episode length, included); monitor_kwargs add the final score and IoU
# to the Monitor logs; policy_kwargs is a Python expression, as the zoo evaluates it (agents.train does too).
# The learning recipe (imitation first, then PPO) is agents/hyperparams/ppo_carve.yml.
IceCarve-v2:
  n_envs: 16
  n_timesteps: !!float 2e5
  policy: "MultiInputPolicy"
  env_kwargs:
    preset: "column"
    target: "random_train"
    horizon: "auto"
  monitor_kwargs: "dict(info_keywords=('score', 'iou'))"
  n_steps: 128
  batch_size: 256
  n_epochs: 4
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(features_extractor_class=__import__('agents.extractors', fromlist=['x']).CarveCNN)"
