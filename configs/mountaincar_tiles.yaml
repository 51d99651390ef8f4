# Tile coding + Sarsa(lambda) on MountainCar: the book's setting (Sutton & Barto 2018, section 12.7, figure 12.10).
# Run: somtd-train --config configs/mountaincar_tiles.yaml
# The book's protocol (no 200-step cap, 100 runs): scripts/reproduce_baselines.py --protocol book
seed: 0
episodes: 500
agents: 1

env:
  name: mountaincar
  num_envs: 1
  max_steps: 200       # Gymnasium's MountainCar-v0 cap; the book has none (reproduce_baselines.py sets 100000)

agent:
  learner: sarsa
  value: tiles
  gamma: 1.0
  epsilon: 0.0         # zero initial values with rewards of -1: optimistic, exploration without epsilon
  value_init: 0.0
  tiles:
    tilings: 8         # 8 tilings of 8x8 over position and velocity
    per_dim: 8
    size: 4096         # the book's index hash table size (the 792-tile grid fits: no hashing)
    alpha: 1.2         # alpha x 8 = 1.2, each tiling steps 0.15: figure 12.10's best at lambda 0.9
  sarsa:               # (between its lambda .92 curve, best at 1.1-1.2, and .84, best at ~1.3)
    trace_decay: 0.9
    traces: replacing

logging:
  eval_every: 0
