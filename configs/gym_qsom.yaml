# Any Gymnasium env with Discrete actions by model-free Q-learning on a Q-SOM (here gym:CartPole-v1).
# Run: somtd-train --config gym_qsom.yaml --set env.name=gym:Acrobot-v1      (docs/control.md)
# Results: docs/results/control.md. Tuned with somtd-sweep --objective eval_return100 (seeds below 1000; sweeps in
# docs/results/control_tuning.json): a fixed pre-classified map (online.refine: false); on gym:CartPole-v1 seeds
# 0-1 eta2 0.3 and epsilon 0.1 were best of {0.1, 0.3} x {0.02, 0.1} (qA), then eta2 1.0 better still (500 and
# 341, qB); round 2 confirmed eta2 1.0 against 0.3 on the native CartPole, MountainCar and Acrobot, seeds 2-3
# (eval means 362 vs 124, -114 vs -183, -212 vs -314; r2qA). Round 3: Sarsa(lambda) on the same Q-SOM was
# better on Acrobot (-113 vs -212), level on MountainCar and worse on CartPole (271 vs 362; r3qA), so Q-learning.
# Round 4 (native envs, seeds 2-13; r4qA-r4qE): value_init 50 helps CartPole (eval means 434 vs 386 on seeds 2-5,
# 419 vs 262 on 6-13) but hurts MountainCar (-146 vs -115) and Acrobot (-219 vs -180), so value_init stays 0.
# Round 5 (native envs, seeds 50-69; r5qA-r5qI): epsilon schedules (agent.epsilon_final/_decay_steps) do not
# beat the constant 0.1 on all three: 0.1 -> 0.05 over 50k is level (seeds 50-69: CartPole 320 vs 311, Acrobot
# -231 vs -240, MountainCar -125 vs -121), a start of 1.0 or 0.3 hurts CartPole (CleanRL's 1.0 -> 0.05 over 50k:
# 134 vs 401 on seeds 50-53), Sarsa(lambda) with a schedule helps Acrobot only, so epsilon stays constant.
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
  eta2: 1.0
  refine: false        # keep the pre-classified map

logging:
  eval_episodes: 100
