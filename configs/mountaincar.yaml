# MountainCar (native, Gymnasium's MountainCar-v0) by SOM TD(0) with the env's exact model, planned before the
# first env step: value sweeps at the prototypes (agent.planning.sweeps, round 6): each neuron's prototype is
# taken as a state and its output weight set to max over a of the reward of holding a for 8 model steps plus V
# after the hold (V = 0 past the goal), repeated until no weight changes by 1e-3 (about 30 sweeps, under a
# second per 8 agents); actions are then chosen by the same held one-level look-ahead. The sweeps use the model
# at the prototypes and no env steps; the 40,000 env steps then add nothing measurable (see online.eta2).
# The paper's one-step learner with rounds 1-4's settings is mountaincar_td0.yaml (the "SOM TD(0) with the
# model" row of docs/results/control.md); round 5's two-step look-ahead is in docs/control.md.
# Run: somtd-train --config mountaincar.yaml     (results: docs/results/control.md; tuning: docs/control.md)
# Round 6 (seeds 100-139, docs/results/control_tuning.json, eval_return100 over 20 greedy episodes; r6mcA-D at
# steps 8, i.e. the swept map before any learning): hold 8 beat 6 and soft_width 0.4-0.5 beat 0.6 on a 30x30
# map (r6mcA, seeds 100-115: -101.2 / -101.8 at depth 1 with 16/16 and 15/16 >= -110, -104.8 at 0.6, hold 6
# -102.9 to -107.2); acting on depth 2 instead of 1 was no better (-101.5 / -101.6); 35x35 and 25x25 maps
# and hold 10 were no better (r6mcB, r6mcC: -102.0 to -110.9), soft_width 0.3 worse; on fresh seeds 116-139
# (r6mcD) soft_width 0.5 -101.2 (23/24, worst -113.8) against 0.4's -102.7 (22/24, worst -125.0), a sample of
# 8000 no better than 4000. Training 40,000 steps afterwards (r6mcE, seeds 100-107): eta2 0.01 -101.4 / -101.8
# (training acts one-step / held) against -102.0 for the same agents untrained, eta2 0.1 and 1.0 worse (-103.2
# to -106.4): online TD(0) moves V off the model's fixed point; eta2 0.01 keeps it there. This config as
# shipped on fresh seeds 140-159 (r6mcF): mean -100.6, 20/20 >= -110 (worst -110.0), 44 s CPU for the 20.
seed: 0
episodes: 0            # no episode limit: the step budget ends training
steps: 40000           # env steps per agent, its E envs together (CleanRL's total_timesteps)
agents: 1

env:
  name: mountaincar    # solved: mean return of 100 episodes >= -110 (summary.json: solved_step)
  num_envs: 8          # E: parallel envs per agent

agent:
  learner: td0_model   # look-ahead through env.model(): the successor of each action
  lookahead_repeat: 8  # every look-ahead edge holds its action 8 model steps: the sweeps' backups and the acts
  lookahead_greedy_only: true  # training acts one-step (cheaper; r6mcE: no worse), greedy acts held
  value: som
  gamma: 1.0
  epsilon: 0.0
  value_init: 0.0      # the sweeps' start (they converge to one fixed point from any start)
  som:
    rows: 30           # 900 prototypes over the (position, velocity) box
    cols: 30
    readout: soft
    soft_width: 0.5    # in mean prototype spacings
  planning:
    sweeps: 2000       # at most; each agent stops once a sweep changes no weight by sweep_tol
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
  eta2: 0.01           # online TD(0) after the sweeps: 0.1 and 1.0 made it worse (r6mcE)
  refine: false        # keep the pre-classified map (the sweeps' prototypes)

logging:
  eval_episodes: 100   # greedy episodes on fresh seeds after training (summary.json: eval_return100)
