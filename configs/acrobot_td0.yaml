# Acrobot (native, Gymnasium's Acrobot-v1) by SOM TD(0) with the env's exact model (the paper's learner): the
# "SOM TD(0) with the model" row of docs/results/control.md and the Acrobot SOM cells of docs/results/baselines.md.
# acrobot.yaml ships Sarsa(lambda) on the same map, which does much better (round 3); these are the settings
# acrobot.yaml had until then (round 2), unchanged.
# Run: somtd-train --config acrobot_td0.yaml     (results: docs/results/control.md; tuning: docs/control.md)
# Tuned on seeds 0-1 (somtd-sweep --objective eval_return100): a fixed pre-classified map (online.refine:
# false); eta2 0.3 and soft_width 0.6 were best of {0.3, 0.6, 1} x {0.6, 1}; soft_width 0.3 or 0.45 and gamma 1
# were worse. Seeds 0-1 were lucky: the held-out seeds score far lower (docs/results/control.md).
# Round 2 (seeds 0-11): Dyna planning (1 backup batch per step) ends at -500 on every seed, eta2 1.0 and
# value_init -50 were no better (r2acA); bigger maps were within the seed noise at two to three times the
# cost (pretrain.sample 8000, 447 neurons: mean -269 on seeds 2-11 against -303 for the shipped 224; 20000,
# 707 neurons: -250 on seeds 2-5 against -271; r2acB, r2acC). Why its training return falls back:
# docs/control.md ("Acrobot: why the training return falls back").
seed: 0
episodes: 0            # no episode limit: the step budget ends training
steps: 50000           # env steps per agent, its E envs together (CleanRL's total_timesteps)
agents: 1

env:
  name: acrobot        # solved: mean return of 100 episodes >= -100 (summary.json: solved_step)
  num_envs: 8          # E: parallel envs per agent

agent:
  learner: td0_model   # one-step look-ahead through env.model(): the successor of each action
  value: som
  gamma: 0.99
  epsilon: 0.0
  value_init: 0.0      # optimistic under -1 per step: systematic exploration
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
  eta2: 0.3
  refine: false        # keep the pre-classified map

logging:
  eval_episodes: 100   # greedy episodes on fresh seeds after training (summary.json: eval_return100)
