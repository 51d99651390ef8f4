# The paper's gridworld (section 5.1) with an 8x8 SOM value map.
# Run: somtd-train --config configs/gridworld_som8.yaml
seed: 0
episodes: 100
agents: 1              # A: independent learners batched together; agent k uses seed + k

env:
  name: gridworld
  num_envs: 1          # E: parallel envs per agent
  max_steps: 1000      # the gridworld's own cap
  gridworld:
    map: paper17       # 17x17, start top-left, goal bottom-right, shortest path 52 moves (53 cells)

agent:
  learner: td0_model   # TD(0) value iteration with a one-step model look-ahead
  value: som
  gamma: 1.0
  epsilon: 0.0         # optimistic init (0 with costs of -1) explores systematically
  value_init: 0.0
  som:
    readout: soft      # 'winner' is the paper's readout; see docs/results/gridworld.md
    soft_width: 0.2    # soft readout width in prototype spacings (tuned: docs/results/gridworld.md)
    rows: 8
    cols: 8
    neighbourhood: gaussian

pretrain:              # phase 1: pre-classification on every free cell
  epochs: 100
  mode: online
  schedule: linear
  sigma_start: 3.0
  sigma_end: 0.5
  eta_start: 0.5
  eta_end: 0.01

online:                # phase 2: value learning (eq. 7) and map refinement (eq. 3)
  sigma: 0.5
  eta: 0.0
  eta2: 1.0
  refine: false

logging:
  checkpoint_every: 50
  eval_every: 20         # TensorBoard eval/* and som/* curves every 20 episodes
  image_every: 50        # TensorBoard IMAGES (value map, neurons, trajectory) every 50 episodes
