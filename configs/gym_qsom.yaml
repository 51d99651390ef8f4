# Any Gymnasium env with Discrete actions by model-free Q-learning on a Q-SOM (here gym:CartPole-v1).
# Run: somtd-train --config gym_qsom.yaml --set env.name=gym:Acrobot-v1      (docs/control.md)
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
  epsilon: 0.05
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
  eta2: 0.5
  refine: true

logging:
  eval_episodes: 100
