# Hybrid PPO fine-tuning a behaviour-cloned policy (`ltima train hppo --init CHECKPOINT
# --hyperparams ltima/training/hyperparams/hppo-finetune.yml`), the recipe of the shipped
# hppo-dagger.pt: a smaller learning rate than from scratch, no entropy bonus, exploration
# around the BC commands at exp(-2.5) v_max = 1.6 m/s, the first 10 updates training only the
# critic, and validation on 100 streets (50 random, 50 hard) every 25 updates.
ltima/MixedStreet-v0:
  num_envs: 32
  num_steps: 64
  gamma: 0.99
  gae_lambda: 0.95
  update_epochs: 4
  minibatches: 4
  lr: 1.0e-4
  clip: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  hidden: [256, 256]
  eval_every: 25
  eval_episodes: 100
  init_log_std: -2.5
  freeze_actor_updates: 10
  torch_threads: 2
