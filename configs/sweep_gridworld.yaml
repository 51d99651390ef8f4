# Base config of the gridworld sweep (paper section 5.1): SOM size x online sigma, 10 seeds per configuration.
# Sweep (4 sizes x 4 sigmas x 10 seeds = 160 members, in 4 populations of 40, one per map size):
#   somtd-sweep --config configs/sweep_gridworld.yaml --grid agent.som.rows+agent.som.cols=6,8,10,12 --grid online.sigma=0.1,0.25,0.5,1 --seeds 10
# then rerun the winner (all 10 seeds):  somtd-train --config runs/<run-name>/best.yaml
# As a plain config it trains the 10x10 map's 10 seeds: somtd-train --config configs/sweep_gridworld.yaml
#
# The readout is the paper's winner readout: there online.sigma is the width of the eq. 7 neighbourhood and
# matters (a 3-seed trial: sigma 0.25-0.5 reached the optimum on most seeds, 1-2 on none). With the soft
# readout and refine off, online.sigma is unused (the soft kernel replaces the neighbourhood): sweep
# agent.som.soft_width there instead.
seed: 0
episodes: 100
agents: 10             # seeds; somtd-sweep's --seeds defaults to this

env:
  name: gridworld
  num_envs: 1
  max_steps: 1000
  gridworld:
    map: paper17       # 17x17, start top-left, goal bottom-right, shortest path 52 moves (53 cells)

agent:
  learner: td0_model   # TD(0) value iteration with a one-step model look-ahead
  value: som
  gamma: 1.0
  epsilon: 0.0         # optimistic init (0 with costs of -1) explores systematically
  value_init: 0.0
  som:
    readout: winner    # the paper's readout (eq. 1)
    rows: 10
    cols: 10
    neighbourhood: gaussian

pretrain:              # phase 1: pre-classification on every free cell
  epochs: 100
  mode: online
  schedule: linear
  sigma_start: 3.0
  sigma_end: 0.5
  eta_start: 0.5
  eta_end: 0.01

online:                # phase 2: value learning (eq. 7); the map stays as pre-classified
  sigma: 0.5
  eta: 0.0
  eta2: 1.0
  refine: false

logging:
  tensorboard: true
  checkpoint_every: 0
