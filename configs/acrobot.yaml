# Acrobot (native, Gymnasium's Acrobot-v1) by SOM TD(0) with the env's exact model, planned before the first env
# step: value sweeps at the prototypes (agent.planning.sweeps, round 6; as mountaincar.yaml): each prototype of
# a 30x30 map is taken as a state and its output weight set to max over a of the discounted reward of holding a
# for 4 model steps plus gamma^4 V after the hold, until no weight moves by 1e-3; the held one-level look-ahead
# then acts greedily, training acts one-step and TD(0) (eta2 0.3) refines the swept values over the 50,000 steps.
# The paper's SOM TD(0) with the model is acrobot_td0.yaml (the "SOM TD(0)" row of control.md); rounds 3-5
# shipped SOM Sarsa(lambda) here (accumulating traces, trace_decay 0.9, eta2 0.5; held out median -118.5, mean
# -129.9; its settings and tuning are in docs/control.md).
# Run: somtd-train --config acrobot.yaml         (results: docs/results/control.md; tuning: docs/control.md)
# Round 6 (seeds 100-127, docs/results/control_tuning.json, eval_return100 over 20 greedy episodes): at 8 env
# steps (the swept map alone) soft_width 1.0 beat 0.8 and 1.2 (r6acA, seeds 100-115: -102.0, 11/16 >= -110,
# against -122.3 and -105.0); in a prototype on seeds 100-103 (10 episodes, no committed raw output) hold 4
# beat 2 and 6 (-402, -149), a depth-2 tree of held actions failed (-478), a 40x40 map and gamma 1 were no
# better. Training 50,000 steps after the sweeps helps a little (r6acB, seeds 100-107: eta2 0.3 -94.0, 0.01
# -95.0, 0.1 -96.1, against -97.4 untrained). As shipped, on fresh seeds 108-127 (r6acC): mean -98.8, median
# -98.7, 18/20 >= -110 but only 3/20 >= -90 (the goal): better than Sarsa(lambda), short of the goal.
seed: 0
episodes: 0            # no episode limit: the step budget ends training
steps: 50000           # env steps per agent, its E envs together (CleanRL's total_timesteps)
agents: 1

env:
  name: acrobot        # solved: mean return of 100 episodes >= -100 (summary.json: solved_step)
  num_envs: 8          # E: parallel envs per agent

agent:
  learner: td0_model   # look-ahead through env.model(): the successor of each action
  lookahead_repeat: 4  # every look-ahead edge holds its action 4 model steps: the sweeps' backups and the acts
  lookahead_greedy_only: true  # training acts one-step, greedy acts held
  value: som
  gamma: 0.99
  epsilon: 0.0
  value_init: 0.0      # the sweeps' start (they converge to one fixed point from any start)
  som:
    rows: 30           # 900 prototypes over Acrobot's 4-D state (observed as 6 features)
    cols: 30
    readout: soft
    soft_width: 1.0    # in mean prototype spacings: wider than MountainCar's 0.5 (a 2-D map over a 4-D state)
  planning:
    sweeps: 1000       # at most; each agent stops once a sweep changes no weight by sweep_tol
    sweep_tol: 1.0e-3

pretrain:
  sample: 4000         # half uniform over the state box, half random-policy states
  epochs: 20
  mode: batch
  sigma_start: 3.0
  sigma_end: 0.5

online:
  sigma: 0.5
  eta: 0.05
  eta2: 0.3            # TD(0) after the sweeps (r6acB: 0.3 edged 0.01 and 0.1)
  refine: false        # keep the pre-classified map (the sweeps' prototypes)

logging:
  eval_episodes: 100   # greedy episodes on fresh seeds after training (summary.json: eval_return100)
