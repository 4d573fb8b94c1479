# PPO hyperparameters for IceCarve-v2, in rl-baselines3-zoo's format (one entry per env id).
#   python -m agents.train --algo ppo                      (reads this entry; CLI flags override it)
#   python -m rl_zoo3.train --algo ppo --env IceCarve-v2 --gym-packages icecarve_env \
#       --conf-file agents/hyperparams/ppo.yml
# env_kwargs go to gym.make (horizon: the episode length, included); monitor_kwargs add the final score and IoU to the
# Monitor logs. Budget: a simple filled shape on the surface-flux preset, sized for a 2-core CPU (~25 env-steps/s).
IceCarve-v2:
  n_envs: 2
  n_timesteps: !!float 2e4
  policy: "MultiInputPolicy"
  env_kwargs:
    preset: "surface_flux"
    target: "square"
    horizon: 100
  monitor_kwargs: "dict(info_keywords=('score', 'iou'))"
  n_steps: 256
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [64, 64]
