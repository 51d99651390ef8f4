# MountainCar (native, Gymnasium's MountainCar-v0) by SOM TD(0) with the env's exact model and a two-step
# look-ahead (agent.lookahead_depth 2: actions chosen by r + max over a' of r' + V(s''); the TD(0) target stays
# one-step); map sized from the data. The paper's one-step learner with round 1-4's settings is
# mountaincar_td0.yaml (the "SOM TD(0) with the model" row of docs/results/control.md).
# Run: somtd-train --config mountaincar.yaml     (results: docs/results/control.md; tuning: docs/control.md)
# Rounds 1-4 (seeds 0-17): see mountaincar_td0.yaml (eta2 0.6, soft_width 0.8; planning, num_envs, bigger
# maps and Sarsa(lambda) did not beat it).
# Round 5 (seeds 40-79, docs/results/control_tuning.json, eval_return100 over 20 greedy episodes): depth 2 or 3
# alone is within the seed noise (r5mcA, r5mcB: -119.5 / -121.1 against depth 1's -123.6 on seeds 48-63,
# -124.8 against -123.5 on 64-79); soft_width 0.6 with eta2 1.0 is the step (r5mcC, seeds 48-55: -111.4 at
# depth 2 against -116.3 to -134.5 for soft_width 0.6/1.0 x eta2 0.6/1.0), and with it depth 2 edges depth 1
# (r5mcD, seeds 56-71: -114.7 against -115.0, eta2 0.8 -120.5 / -123.3; r5mcE, seeds 40-55: -114.1, 7/16 at
# >= -110, against -117.5, 3/16; soft_width 0.5 -117.8 / -119.3, 0.7 at depth 2
# -116.8, r5mcF). On seeds 48-71, where both ran, this config
# averages -113.6 (11/24 >= -110, better on 17 seeds) against mountaincar_td0.yaml's -123.3 (6/24); its own
# depth 1 -115.2 (8/24): most of the gain is the retuned readout, less the look-ahead (1.6x the CPU per step).
seed: 0
episodes: 0            # no episode limit: the step budget ends training
steps: 40000           # env steps per agent, its E envs together (CleanRL's total_timesteps)
agents: 1

env:
  name: mountaincar    # solved: mean return of 100 episodes >= -110 (summary.json: solved_step)
  num_envs: 8          # E: parallel envs per agent

agent:
  learner: td0_model   # look-ahead through env.model(): the successor of each action
  lookahead_depth: 2   # acts on Q_2 = r + max_a' (r' + V(s'')): 9 successors per env and step (3 at depth 1)
  value: som
  gamma: 1.0
  epsilon: 0.0
  value_init: 0.0      # optimistic under -1 per step: systematic exploration
  som:
    rows: auto         # from the representative states: N ~ 5 sqrt(M), aspect from their spread
    cols: auto
    readout: soft
    soft_width: 0.6    # in mean prototype spacings (0.8 at depth 1, mountaincar_td0.yaml)

pretrain:
  sample: 2000         # half uniform over the state box, half random-policy states
  epochs: 20
  mode: batch
  sigma_start: 3.0
  sigma_end: 0.5

online:
  sigma: 0.5
  eta: 0.05
  eta2: 1.0            # 0.6 at depth 1 (mountaincar_td0.yaml)
  refine: false        # keep the pre-classified map

logging:
  eval_episodes: 100   # greedy episodes on fresh seeds after training (summary.json: eval_return100)
