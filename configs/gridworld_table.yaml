# The paper's baseline: a 289-entry look-up table on the 17x17 gridworld (eq. 5 with alpha = 1).
# Run: somtd-train --config configs/gridworld_table.yaml
seed: 0
episodes: 100
agents: 1

env:
  name: gridworld
  num_envs: 1
  max_steps: 1000
  gridworld:
    map: paper17

agent:
  learner: td0_model
  value: table
  gamma: 1.0
  epsilon: 0.0
  value_init: 0.0
  table:
    alpha: 1.0         # 1 is the paper's eq. 5

logging:
  checkpoint_every: 50
  eval_every: 20         # TensorBoard eval/* and som/* curves every 20 episodes
  image_every: 50        # TensorBoard IMAGES (value map, neurons, trajectory) every 50 episodes
