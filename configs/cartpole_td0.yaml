# CartPole (native, Gymnasium's CartPole-v1) by SOM TD(0) with the env's exact model and the paper's one-step
# look-ahead (agent.lookahead_depth 1): the "SOM TD(0) with the model" row of docs/results/control.md.
# cartpole.yaml ships the same learner acting on a held-action look-ahead (round 5); these are the settings
# cartpole.yaml had until then (round 2), unchanged.
# Run: somtd-train --config cartpole_td0.yaml      (results: docs/results/control.md; tuning: docs/control.md)
# Tuned on seeds 0-17 (somtd-sweep --objective eval_return100; sweeps in docs/results/control_tuning.json): a
# fixed pre-classified map (online.refine: false) is the big step (eval 437, 450 against 102, 128 with
# refinement, cpA/cpB); soft_width 0.6 was best of {0.4, 0.6, 1}; gamma 0.99-0.999, epsilon 0-0.01 and
# 2000-5000 samples tie (cpC, cpD). Round 2: eta2 0.6 beat 0.3 (seeds 2-5: mean 480, 3/4 >= 475, against
# 450, 1/4; r2cpA) and held on seeds 6-17 (7/12 >= 475; r2cpB, r2cpC); value_init 100 or 200 (optimistic)
# was worse on seeds 2-5 (mean 353-369, r2cpA; it had looked best on seeds 0-1), and Dyna planning (1 or 2
# two-sided backups per step) did not help (r2cpB, r2cpC).
seed: 0
episodes: 0            # no episode limit: the step budget ends training
steps: 50000           # env steps per agent, its E envs together (CleanRL's total_timesteps)
agents: 1

env:
  name: cartpole       # solved: mean return of 100 episodes >= 475 (summary.json: solved_step)
  num_envs: 8          # E: parallel envs per agent

agent:
  learner: td0_model   # one-step look-ahead through env.model(): the successor of each action
  value: som
  gamma: 0.99
  epsilon: 0.01
  value_init: 0.0
  som:
    rows: auto         # from the representative states: N ~ 5 sqrt(M), aspect from their spread
    cols: auto
    readout: soft

pretrain:
  sample: 2000         # half uniform over the state box, half random-policy states
  epochs: 20
  mode: batch
  sigma_start: 3.0
  sigma_end: 0.5

online:
  sigma: 0.5
  eta: 0.05
  eta2: 0.6
  refine: false        # keep the pre-classified map: refinement drifts the prototypes and unlearns

logging:
  eval_episodes: 100   # greedy episodes on fresh seeds after training (summary.json: eval_return100)
