# acrobot.yaml as rounds 3-5 shipped it (round 6 ships value sweeps there): Acrobot-v1 by SOM Sarsa(lambda):
# model-free, on-policy, accumulating eligibility traces over a Q-SOM (a fixed pre-classified map sized from the
# data, soft readout, Q per neuron and action).
# Run: somtd-train --config acrobot_sarsa.yaml        (results: docs/results/control.md; tuning: docs/control.md)
# The paper's SOM TD(0) with the model is acrobot_td0.yaml (the "SOM TD(0)" row of control.md).
# Tuned on seeds 2-33 (somtd-sweep --objective eval_return100; sweeps in docs/results/control_tuning.json):
# Sarsa(lambda) beat the shipped TD(0) on the tuning seeds (seeds 2-5: mean -112.8 against -270.6 for TD(0),
# r2acD; seeds 6-13: -112.2, r2acE). Replacing traces, trace_decay 0.9 beat 0.5 (r2acD) and tied 0.8 (r3acD,
# r3acE), 0.95 was worse (r3acA); eta2 1.0 beat 0.3 and 0.6 (r2acD, r2acE) and tied 0.8 (r3acF, r3acG);
# soft_width 0.6 beat 0.5 and 0.8 (r3acA, r3acD); gamma 1 and epsilon 0.02 were worse (r3acC); a 447-neuron
# map (pretrain.sample 8000) with num_envs 4 was within the seed noise (r3acB) at several times the CPU.
# Then accumulating traces with eta2 0.5 beat those replacing ones with eta2 1.0 over seeds 2-33 (mean -128.3
# against -145.2, 1 seed below -200 against 4; the medians tie, -126.5 and -123.3; r3acH, r3acI against r2acD,
# r2acE, r3acA, r3acE), and beat eta2 0.3 (seeds 2-17) and 1.0 (seeds 18-33) with accumulating traces; with
# them trace_decay 0.8 and 0.95 tie 0.9 (seeds 2-17: -131.8 and -128.9 against -132.9; r3acJ).
seed: 0
episodes: 0            # no episode limit: the step budget ends training
steps: 50000           # env steps per agent, its E envs together (CleanRL's total_timesteps)
agents: 1

env:
  name: acrobot        # solved: mean return of 100 episodes >= -100 (summary.json: solved_step)
  num_envs: 8          # E: parallel envs per agent

agent:
  learner: sarsa       # Sarsa(lambda) on a Q-SOM (somtd.learners.sarsa); no model
  value: som
  gamma: 0.99
  epsilon: 0.0
  value_init: 0.0      # optimistic under -1 per step: systematic exploration (epsilon 0)
  sarsa:
    trace_decay: 0.9   # lambda: traces decay by gamma * 0.9 per step
    traces: accumulating  # activations add up: fewer seeds that fail than with replacing traces (r3acH, r3acI)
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
  eta2: 0.5            # the trace step (the 8 envs' steps add up)
  refine: false        # keep the pre-classified map

logging:
  eval_episodes: 100   # greedy episodes on fresh seeds after training (summary.json: eval_return100)
