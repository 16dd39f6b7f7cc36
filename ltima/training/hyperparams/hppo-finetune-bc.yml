# Hybrid PPO fine-tuning dagger.pt with the expert's demonstrations in the loss (DAPG-style;
# ltima/training/rl/hppo.py, `bc_coef`): hppo-finetune.yml's settings, plus every minibatch taking as
# many demonstration rows and adding 0.25 x a behaviour-cloning loss on them. Run as
#   ltima train hppo --env ltima/MixedStreet-v0 --steps 1000000 --seed 0 \
#       --init dagger --hyperparams ltima/training/hyperparams/hppo-finetune-bc.yml \
#       --data data/demos-robust --data data/demos-robust-hard2
# (the demonstrations of bc.pt and dagger.pt: ltima/training/checkpoints/bc.md says how they are made).
# It halves RL-after-DAgger's median arrival regret for 4-5 points of success (README).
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
  torch_threads: 1
  bc_coef: 0.25
