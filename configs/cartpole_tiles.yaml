# Tile coding + Sarsa(lambda) on CartPole: the book-style baseline beside cartpole.yaml's SOM (issue 15).
# Run: somtd-train --config configs/cartpole_tiles.yaml
# Grid of value functions x learners: scripts/reproduce_baselines.py --protocol grid (docs/results/baselines.md)
seed: 0
episodes: 0            # no episode limit: the step budget ends training (cartpole.yaml's)
steps: 50000
agents: 1

env:
  name: cartpole
  num_envs: 8

agent:
  learner: sarsa
  value: tiles
  gamma: 0.99
  epsilon: 0.01
  value_init: 0.0
  tiles:
    tilings: 8         # 8 tilings over all 4 scaled dims (x, x_dot, theta, theta_dot)
    per_dim: 6
    size: 4096         # the 8 x 7 x 9 x 11 x 13-tile grid is hashed into 4096 weights per action (tiles3)
    alpha: 1.0          # best of {0.25, 0.5, 1.0} on seeds 0-1 (greedy eval), at this budget
  sarsa:
    trace_decay: 0.9
    traces: replacing

logging:
  eval_episodes: 100
