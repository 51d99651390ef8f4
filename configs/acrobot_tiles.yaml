# Tile coding + Sarsa(lambda) on Acrobot: the book-style baseline beside acrobot.yaml's SOM (issue 15).
# Run: somtd-train --config configs/acrobot_tiles.yaml
# Grid of value functions x learners: scripts/reproduce_baselines.py --protocol grid (docs/results/baselines.md)
seed: 0
episodes: 0            # no episode limit: the step budget ends training (acrobot.yaml's)
steps: 50000
agents: 1

env:
  name: acrobot
  num_envs: 8

agent:
  learner: sarsa
  value: tiles
  gamma: 0.99
  epsilon: 0.0          # zero initial values under -1 per step: optimistic, exploration without epsilon
  value_init: 0.0
  tiles:
    tilings: 8         # 8 tilings over all 6 scaled dims (cos, sin of both angles, both velocities)
    per_dim: 4         # best of {4, 6} x alpha {0.25, 0.5, 1.0} on seeds 0-3 with random eval ties (mean eval
    size: 4096         # -165 against -274 for the earlier 6 / 0.5): docs/results/baselines_tuning.json
    alpha: 0.25        # (the 5^6 grid's tiles per tiling are hashed into 4096 weights per action, tiles3)
  sarsa:
    trace_decay: 0.9
    traces: replacing

logging:
  eval_episodes: 100
