# The driving Khepera (issue 16): obstacle avoidance that goes somewhere, with a learned V that chooses. The
# paper's robot (section 5.2: 8 IR sensors, 3 actions, a SOM value function, 50-step episodes, epsilon 0.01)
# with a reward for forward progress (50 per metre) that the look-ahead sees: the model predicts each action's
# pose, so r(s, a) + gamma * V(f(s, a)) includes the predicted progress and contact, and gamma 0.7 lets the
# learned V of the predicted sensor readings choose too (which way to turn at a wall: toward open space).
# A turn that undoes the previous step's turn costs 0.3 (env.khepera.turn_reversal_cost): without it the
# greedy look-ahead rocks left-right at walls (docs/results/khepera.md, diagnosis). A step in contact costs 2
# (env.khepera.collision_reward -2, the paper's -1 doubled): against -1 a forward step's +0.5 plus V differences
# (of order 0.5 / (1 - gamma) = 1.7) overruled the predicted contact on some seeds; tuned with --part contact in
# office and cluttered, with and without sensor noise, on seeds 0-15 (-2 is the weakest penalty with no seed
# colliding there; -3 to -10 drive less far without noise). Held out, no seed collides in any arena, with or
# without noise, for 0.006-0.012 m less distance than -1. What V does shows in the ablation row of
# docs/results/khepera.md: this config at gamma 0 (V out of the score, always turning left at a wall) ends
# nearer its start in all four arenas and drives less far in office (about as far in cluttered and corridor,
# farther in random).
# Soft readout, half the pre-classification sample near obstacles, prototypes frozen after pre-classification.
# Tuned in office (the contact penalty in office and cluttered) with seeds below 1000; reported in
# docs/results/khepera.md (driving section) on seeds 1000-1019 in office, cluttered and two arenas never used
# for tuning (corridor, random).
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
    forward_reward: 50.0 # reward per metre driven forward (0.5 per 1 cm forward step)
    turn_reversal_cost: 0.3   # a turn undoing the previous step's turn costs 0.3 (the look-ahead sees it)
    collision_reward: -2.0    # per step in contact; the model predicts it (-1 let V overrule it on some seeds)
    pretrain_near: 0.5   # half the pre-classification sample within 5 cm of a wall or block
    collision_ends_episode: false

agent:
  learner: td0_model
  value: som
  gamma: 0.7
  epsilon: 0.01
  value_init: 0.0
  model_reward: true     # the look-ahead is r(s, a) + gamma * V(f(s, a)): it sees the predicted progress and contact
  bootstrap_truncated: false   # the 50-step limit is the end of the return
  som:
    readout: soft        # V from all neurons, weighted by closeness (smoother near walls than the winner)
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
  sigma: 0.1             # the paper's value; no effect here (soft readout, prototypes frozen)
  eta: 0.3
  eta2: 0.5
  refine: false          # prototypes frozen after pre-classification: V's values keep their states

logging:
  checkpoint_every: 50
  eval_every: 20         # TensorBoard eval/* and som/* curves every 20 episodes
  image_every: 50        # TensorBoard IMAGES (value map, neurons, trajectory) every 50 episodes
