# Figure 6's setting (the default khepera.yaml before issue 16): the paper's Khepera experiment (section 5.2)
# with 8 IR sensors, 3 actions, a 30x30 SOM, 50-step episodes, epsilon 0.01, gamma 1, online sigma 0.1 and eta
# 0.3, but the look-ahead over V(f(s, a)) only: collisions are learned through V, which gives the learning
# curve of figure 6 (khepera_paper.yaml adds the model's reward and has almost nothing left to learn).
# It learns to turn on the spot: 0 collisions, little distance (khepera.yaml is the robot that drives).
# Run: somtd-train --config khepera_fig6.yaml
seed: 0
episodes: 100
agents: 1

env:
  name: khepera
  num_envs: 1
  max_steps: 50          # the paper's episode length
  khepera:
    arena: office        # built-in arena (empty, office, cluttered) or a path to an arena YAML file
    forward_reward: 0.0  # the paper's reward: -1 per step ending in contact, nothing for moving
    collision_ends_episode: false

agent:
  learner: td0_model
  value: som
  gamma: 1.0
  epsilon: 0.01
  value_init: 0.0
  model_reward: false    # the look-ahead sees only V(predicted next sensors): collisions are learned through V
  bootstrap_truncated: false   # with gamma = 1 the 50-step limit is the end of the return
  som:
    readout: winner      # the paper's readout
    rows: 30
    cols: 30
    neighbourhood: gaussian

pretrain:                # phase 1: sensor vectors from random poses in the arena
  sample: 5000
  epochs: 90             # the paper's 90 epochs
  mode: batch
  schedule: linear
  sigma_start: 10.0
  sigma_end: 0.5

online:                  # phase 2
  sigma: 0.1             # the paper's values
  eta: 0.3
  eta2: 0.5
  refine: true

logging:
  checkpoint_every: 50
  eval_every: 20         # TensorBoard eval/* and som/* curves every 20 episodes
  image_every: 50        # TensorBoard IMAGES (value map, neurons, trajectory) every 50 episodes
