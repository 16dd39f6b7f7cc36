# Hybrid PPO (ltima/training/rl/hppo.py) per env id; keys are fields of ltima.training.rl.hppo.HPPOArgs.
# `ltima train hppo --env ID` reads the table of ID (else `default`, else HPPOArgs' defaults);
# flags given on the command line (--steps, --seed, --init) win.
ltima/RandomStreet-v0:
  num_envs: 32
  num_steps: 64
  gamma: 0.99
  gae_lambda: 0.95
  update_epochs: 4
  minibatches: 4
  lr: 3.0e-4
  clip: 0.2
  ent_coef: 0.003
  vf_coef: 0.5
  hidden: [256, 256]
  eval_every: 25
  eval_episodes: 60
# From scratch on the even mix of random and hard streets, with the route features
# (`--features route`), the potential-based shaping by the cost-to-go (`shaping`) and a
# reverse curriculum (`reverse_curriculum`: over the first half of the steps, most episodes
# start on the street's shortest path, ever farther back from the goal; ltima/training/rl/hppo.py).
# The recipe of hppo-reverse.pt: `ltima train hppo --env ltima/MixedStreet-v0 --steps 2000000
# --features route`.
ltima/MixedStreet-v0:
  num_envs: 32
  num_steps: 64
  gamma: 0.99
  gae_lambda: 0.95
  update_epochs: 4
  minibatches: 4
  lr: 3.0e-4
  clip: 0.2
  ent_coef: 0.003
  vf_coef: 0.5
  hidden: [256, 256]
  eval_every: 25
  eval_episodes: 60
  shaping: 1.0
  reverse_curriculum: 0.5
