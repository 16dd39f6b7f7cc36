# The leaderboard's entries (ltima aggregate --entries docs/evaluation/entries.yml): each a method
# with its runs. A run is a policy spec (ltima evaluate's grammar) or a folder of run folders
# (what `ltima train --out FOLDER` leaves, one per seed). The promoted recipes (the README's
# headline table) have five seeds, trained into runs/seeds/ (an ignored folder) by their `train`
# command; the other shipped checkpoints are one run each, the shipped seed. docs/leaderboard.md
# says how to add an entry.
milp:
  runs: [milp]
  kind: the expert (receding-horizon MILP, eq. 40)
  budget: a MILP per decision (200 nodes)
shield:dagger:
  runs: [shield:runs/seeds/dagger]
  kind: imitation behind the shield (the expert as fallback)
  train: ltima train dagger --data data/demos-robust --data data/demos-robust-hard2 --features route --hidden 512 512 256 --mirror --rounds 3 --episodes-per-round 120 --hard-fraction 0.5 --workers 2 --seed {seed}
  budget: 21,075 demonstration labels + 3 x 120 DAgger episodes
  seeds: [0, 1, 2, 3, 4]
filter:dagger:
  runs: [filter:runs/seeds/dagger]
  kind: imitation behind the filter (fixed commands, no MILP)
  train: ltima train dagger --data data/demos-robust --data data/demos-robust-hard2 --features route --hidden 512 512 256 --mirror --rounds 3 --episodes-per-round 120 --hard-fraction 0.5 --workers 2 --seed {seed}
  budget: 21,075 demonstration labels + 3 x 120 DAgger episodes
  seeds: [0, 1, 2, 3, 4]
hppo-dagger:
  runs: [runs/seeds/hppo-dagger]
  kind: RL after imitation (hybrid PPO from dagger)
  train: ltima train hppo --env ltima/MixedStreet-v0 --steps 1000000 --init ltima/training/checkpoints/dagger.pt --hyperparams ltima/training/hyperparams/hppo-finetune.yml --seed {seed}
  budget: dagger's + 1 M env steps
  seeds: [0, 1, 2, 3, 4]
dagger:
  runs: [runs/seeds/dagger]
  kind: imitation (DAgger)
  train: ltima train dagger --data data/demos-robust --data data/demos-robust-hard2 --features route --hidden 512 512 256 --mirror --rounds 3 --episodes-per-round 120 --hard-fraction 0.5 --workers 2 --seed {seed}
  budget: 21,075 demonstration labels + 3 x 120 DAgger episodes
  seeds: [0, 1, 2, 3, 4]
hppo-reverse:
  runs: [runs/seeds/hppo-reverse]
  kind: RL from reward (hybrid PPO, shaped, reverse curriculum)
  train: ltima train hppo --env ltima/MixedStreet-v0 --steps 2000000 --features route --seed {seed}
  budget: 2 M env steps
  seeds: [0, 1, 2, 3, 4]
hsac:
  runs: [runs/seeds/hsac]
  kind: RL from reward (hybrid SAC, shaped, reverse curriculum)
  train: ltima train hsac --env ltima/MixedStreet-v0 --steps 1000000 --features route --seed {seed}
  budget: 1 M env steps
  seeds: [0, 1, 2, 3, 4]
route-follower:
  runs: [route-follower]
  kind: heuristic (the cost-to-go's route, braking for corners)
goal-seeker:
  runs: [goal-seeker]
  kind: heuristic (12 m/s straight at the goal)
bc:
  runs: [bc]
  kind: imitation (BC; shipped seed)
  train: ltima train bc --data data/demos-robust --data data/demos-robust-hard2 --features route --hidden 512 512 256 --mirror --seed {seed}
  budget: 21,075 demonstration labels
  seeds: [0]
bc-plain:
  runs: [bc-plain]
  kind: imitation (BC, plain labels; shipped seed)
  train: ltima train bc --data data/demos --seed {seed}
  seeds: [0]
hppo-bc:
  runs: [hppo-bc]
  kind: RL after imitation (hybrid PPO from bc-plain; shipped seed)
  train: ltima train hppo --env ltima/RandomStreet-v0 --steps 1000000 --init ltima/training/checkpoints/bc-plain.pt --seed {seed}
  budget: bc-plain's + 1 M env steps
  seeds: [0]
hppo:
  runs: [hppo]
  kind: RL from reward (hybrid PPO; shipped seed)
  train: ltima train hppo --env ltima/RandomStreet-v0 --steps 2000000 --seed {seed}
  budget: 2 M env steps
  seeds: [0]
hppo-lag:
  runs: [hppo-lag]
  kind: RL from reward (hybrid PPO-Lagrangian; shipped seed)
  train: ltima train hppo --env ltima/RandomStreet-v0 --steps 2000000 --cost-limit 0.02 --seed {seed}
  budget: 2 M env steps
  seeds: [0]
ppo:
  runs: [ppo]
  kind: RL from reward (SB3 PPO, flat Box; shipped seed)
  train: ltima train ppo --env ltima/RandomStreet-v0 --steps 2000000 --seed {seed}
  budget: 2 M env steps
  seeds: [0]
sac:
  runs: [sac]
  kind: RL from reward (SB3 SAC, flat Box; shipped seed)
  train: ltima train sac --env ltima/RandomStreet-v0 --steps 300000 --seed {seed}
  budget: 0.3 M env steps
  seeds: [0]
maskppo:
  runs: [maskppo]
  kind: RL from reward (MaskablePPO, command table; shipped seed)
  train: ltima train maskppo --env ltima/RandomStreet-v0 --steps 2000000 --seed {seed}
  budget: 2 M env steps
  seeds: [1]
random:
  runs: [random]
  kind: the floor (uniform random)
