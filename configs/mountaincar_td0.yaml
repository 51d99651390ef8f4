# MountainCar (native, Gymnasium's MountainCar-v0) by SOM TD(0) with the env's exact model and the paper's one-step
# look-ahead (the "SOM TD(0) with the model" row of docs/results/control.md); map sized from the data.
# mountaincar.yaml ships the same learner with value sweeps at the prototypes and a held look-ahead (round 6;
# round 5's was a two-step look-ahead); these are the settings mountaincar.yaml had in rounds 1-4, unchanged.
# Run: somtd-train --config mountaincar_td0.yaml     (results: docs/results/control.md; tuning: docs/control.md)
# Tuned on seeds 0-3 (somtd-sweep --objective eval_return100): a fixed pre-classified map (online.refine:
# false), eta2 0.6 and soft_width 0.8 were best of {0.1, 0.3, 0.6, 0.8, 1} x {0.4, 0.8, 1, 1.3}; the auto
# 15x15 map beat 20x20 and 25x25 at this budget (eval -113 against -158 and -193, 4 seeds).
# Round 2 (seeds 4-17, docs/results/control_tuning.json): Dyna planning (agent.planning.steps 1 or 4, r2mcA,
# r2mcB) and num_envs 2 or 4 (r2mcC) did not beat this config (means within the seed noise of 5-7).
seed: 0
episodes: 0            # no episode limit: the step budget ends training
steps: 40000           # env steps per agent, its E envs together (CleanRL's total_timesteps)
agents: 1

env:
  name: mountaincar    # solved: mean return of 100 episodes >= -110 (summary.json: solved_step)
  num_envs: 8          # E: parallel envs per agent

agent:
  learner: td0_model   # one-step look-ahead through env.model(): the successor of each action
  value: som
  gamma: 1.0
  epsilon: 0.0
  value_init: 0.0      # optimistic under -1 per step: systematic exploration
  som:
    rows: auto         # from the representative states: N ~ 5 sqrt(M), aspect from their spread
    cols: auto
    readout: soft
    soft_width: 0.8    # in mean prototype spacings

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
  refine: false        # keep the pre-classified map

logging:
  eval_episodes: 100   # greedy episodes on fresh seeds after training (summary.json: eval_return100)
