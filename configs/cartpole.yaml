# CartPole (native, Gymnasium's CartPole-v1) by SOM TD(0) with the env's exact model, acting on a 4-level
# look-ahead whose edges hold their action 4 steps (agent.lookahead_depth 4, lookahead_repeat 4: the model's
# tree of every 4-action sequence over 16 steps, 0.32 s; the TD(0) target stays the paper's one-step
# r + gamma V(s')). cartpole_td0.yaml is the paper's one-step learner
# (round 2's settings, this file until round 5). Map sized from the data.
# Run: somtd-train --config cartpole.yaml      (results: docs/results/control.md; tuning: docs/control.md)
# Round 5 (tuning seeds 26-65, below 1000; somtd-sweep --objective eval_return100, sweeps r5cpA-r5cpE in
# docs/results/control_tuning.json): depth 4 beat depth 1, 2, 3, 5, 6 (r5cpA, r5cpC; seeds 26-49 at round 2's
# settings: 12/24 >= 475 against 11/24 for depth 1, depths 2-3 4-5/24); at depth 4 gamma 0.999 and epsilon 0.05
# (15/24, r5cpB, r5cpC) and then eta2 1.0 (18/24 with soft_width 0.6 against 15/24 with eta2 0.6; soft_width
# 0.4 or 0.8 16/24, r5cpD); fresh seeds 50-65 confirmed it (11/16 against 7/16 for depth 1 with the same
# gamma, epsilon and eta2, r5cpE). Holding each edge's action (seeds 26-49, r5cpF): repeat 4 24/24 >= 475
# (mean 499.7), repeat 2 22/24, against 18/24 without. Depth 4 costs 16 times the value reads of depth 1 per step.
# Earlier rounds (depth 1, seeds 0-33): a fixed pre-classified map (online.refine: false) is the big step;
# soft_width 0.6 best of {0.4, 0.6, 1}; eta2 0.6 beat 0.3 (r2cpA-C); optimistic value_init and Dyna planning
# did not help (see cartpole_td0.yaml).
seed: 0
episodes: 0            # no episode limit: the step budget ends training
steps: 50000           # env steps per agent, its E envs together (CleanRL's total_timesteps)
agents: 1

env:
  name: cartpole       # solved: mean return of 100 episodes >= 475 (summary.json: solved_step)
  num_envs: 8          # E: parallel envs per agent

agent:
  learner: td0_model   # look-ahead through env.model() / env.model_states(): every action sequence
  value: som
  gamma: 0.999
  epsilon: 0.05
  lookahead_depth: 4   # 2^4 = 16 leaves per env and step (K = 2)
  lookahead_repeat: 4  # each edge holds its action 4 model steps: the tree sees 16 steps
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
  eta2: 1.0
  refine: false        # keep the pre-classified map: refinement drifts the prototypes and unlearns

logging:
  eval_episodes: 100   # greedy episodes on fresh seeds after training (summary.json: eval_return100)
