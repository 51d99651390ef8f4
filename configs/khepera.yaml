# The driving Khepera (issue 16): obstacle avoidance that goes somewhere. The paper's robot (section 5.2: 8 IR
# sensors, 3 actions, a SOM value function, 50-step episodes, epsilon 0.01) with a reward for forward progress
# that the look-ahead sees: the model predicts each action's pose, so r(s, a) + gamma * V(f(s, a)) includes the
# predicted progress and the predicted contact. At gamma 0 the score is r(s, a) alone: the SOM learns V, but V
# chooses no action (a model-predictive avoider). Every setting with gamma > 0 tried (docs/results/khepera.md:
# the V rows and the diagnosis table) drove less far than this robot and than the Braitenberg avoider in the
# unseen arenas, or collided more; the diagnosis says why (the greedy turns rock left-right at walls).
# Tuned on office and cluttered with seeds below 1000; reported in docs/results/khepera.md (driving section) on
# seeds 1000-1019 in office, cluttered and two arenas never used for tuning (corridor, random).
# khepera_paper.yaml is the paper as written, khepera_fig6.yaml the setting of figure 6's learning curve.
# Run: somtd-train --config khepera.yaml
seed: 0
episodes: 100
agents: 1

env:
  name: khepera
  num_envs: 1
  max_steps: 50          # the paper's episode length
  khepera:
    arena: office        # built-in arena (empty, office, cluttered, corridor, random) or a path to an arena YAML
    forward_reward: 5.0  # reward per metre driven forward (0.05 per 1 cm forward step); -1 per step in contact
    collision_ends_episode: false

agent:
  learner: td0_model
  value: som
  gamma: 0.0
  epsilon: 0.01
  value_init: 0.0
  model_reward: true     # the look-ahead is r(s, a) + gamma * V(f(s, a)): it sees the predicted progress and contact
  bootstrap_truncated: false   # the 50-step limit is the end of the return
  som:
    readout: winner      # the paper's readout
    rows: 10
    cols: 10
    neighbourhood: gaussian

pretrain:                # phase 1: sensor vectors from random poses in the arena
  sample: 5000
  epochs: 90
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
