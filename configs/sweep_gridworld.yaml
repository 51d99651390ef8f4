# Sweep of the paper's gridworld (section 5.1): SOM size x online sigma, 10 seeds per configuration.
# Run:   somtd-sweep --config configs/sweep_gridworld.yaml
#        (4 sizes x 4 sigmas x 10 seeds = 160 members in 4 populations of 40, one per map size)
# Then:  somtd-train --config runs/<run-name>/best.yaml    (the best configuration, all 10 seeds)
# The `sweep:` section is read by somtd-sweep only; any --grid / --search on the command line replaces its
# grid, and --seeds / --objective override it. Everything else is an ordinary somtd-train config.
sweep:
  seeds: 10                      # seed_j = seed + j
  objective: episodes_to_optimal # first episode whose return is the optimum (-52); never = episodes + 1
  grid:
    agent.som.rows+agent.som.cols: [6, 8, 10, 12]   # linked keys: square maps 6x6 .. 12x12
    online.sigma: [0.25, 0.5, 1.0, 2.0]

seed: 0
episodes: 100

env:
  name: gridworld
  map: paper17         # 17x17, start top-left, goal bottom-right, shortest path 52 moves
  num_envs: 1
  max_steps: 1000

agent:
  learner: td0_model
  value: som
  readout: soft
  soft_width: 1.0
  gamma: 1.0
  epsilon: 0.0
  value_init: 0.0
  som:
    rows: 10
    cols: 10
    neighbourhood: gaussian

pretrain:
  epochs: 100
  mode: online
  schedule: linear
  sigma_start: 3.0
  sigma_end: 0.5
  eta_start: 0.5
  eta_end: 0.01

online:
  sigma: 0.5
  eta: 0.0
  eta2: 0.5
  refine: false

logging:
  tensorboard: true
  checkpoint_every: 0
