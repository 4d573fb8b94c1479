# SAC hyperparameters for IceCarve-v2, in rl-baselines3-zoo's format (one entry per env id).
#   python -m agents.train --algo sac                      (reads this entry; CLI flags override it)
#   python -m rl_zoo3.train --algo sac --env IceCarve-v2 --gym-packages icecarve_env \
#       --conf-file agents/hyperparams/sac.yml
# The replay buffer holds float32 maps (2 x 32 x 32 per observation, twice per transition): 20k transitions
# take ~330 MB.
IceCarve-v2:
  n_envs: 1
  n_timesteps: !!float 2e4
  policy: "MultiInputPolicy"
  env_kwargs:
    preset: "surface_flux"
    target: "square"
    horizon: 100
  monitor_kwargs: "dict(info_keywords=('score', 'iou'))"
  learning_rate: !!float 3e-4
  buffer_size: 20000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: "auto"
  policy_kwargs:
    net_arch: [256, 256]
