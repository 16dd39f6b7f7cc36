# sb3-contrib MaskablePPO on the discrete action (ltima/training/rl/sb3_baselines.py), with the flat-Box
# PPO's settings (ppo.yml) for a like-for-like comparison. Keys that are fields of
# ltima.training.rl.sb3_baselines.SB3Args set them; the others are keyword arguments of MaskablePPO.
ltima/RandomStreet-v0:
  num_envs: 32
  eval_every: 51200
  eval_episodes: 60
  n_steps: 64
  batch_size: 512
  n_epochs: 4
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.003
