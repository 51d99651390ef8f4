# Any Gymnasium env with Discrete actions by model-free Q-learning on a Q-SOM (here gym:CartPole-v1).
# Run: somtd-train --config gym_qsom.yaml --set env.name=gym:Acrobot-v1      (docs/control.md)
# Results: docs/results/control.md. Tuned on gym:CartPole-v1, seeds 0-1 (somtd-sweep --objective eval_return100):
# a fixed pre-classified map (online.refine: false); eta2 0.3 and epsilon 0.1 were best of {0.1, 0.3} x {0.02, 0.1}
# (eval 58 and 173 against 10-34 for the others). A later sweep (qB in docs/results/control_tuning.json, done
# after the held-out run had started) found eta2 1.0 better (500 and 341): the next setting to try; not adopted,
# so that this file stays the config docs/results/control.md measured.
seed: 0
episodes: 0            # no episode limit: the step budget ends training
steps: 100000          # env steps per agent, its E envs together
agents: 1

env:
  name: gym:CartPole-v1   # any id; keyword arguments of gymnasium.make in env.gym.kwargs
  num_envs: 8
  gym:
    kwargs: {}

agent:
  learner: qlearning   # no model: Q(s, a) per neuron and action
  value: som
  gamma: 0.99
  epsilon: 0.1
  value_init: 0.0
  som:
    rows: auto
    cols: auto
    readout: soft

pretrain:
  sample: 2000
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
  eval_episodes: 100
