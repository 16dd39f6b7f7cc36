# SB3 SAC on the flat Box action (ltima/training/rl/sb3_baselines.py). Keys that are fields of
# ltima.training.rl.sb3_baselines.SB3Args set them; the others are keyword arguments of SB3's SAC.
ltima/RandomStreet-v0:
  num_envs: 8
  eval_every: 51200
  eval_episodes: 60
  learning_rate: 3.0e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.99
  train_freq: 1
  gradient_steps: 2
