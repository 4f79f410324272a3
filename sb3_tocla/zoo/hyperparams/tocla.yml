# TOCLA: the RL Baselines3 Zoo's hyper-parameters (python -m sb3_tocla.zoo train --algo tocla --env ENV).
# Every constructor argument of the class can be given here; the others keep their defaults.

# The paper's benchmark. Its Table III values (the class defaults, written out), 50,000 steps:
# about the paper's 150 episodes, whose median length was 34,000 to 41,000 steps here. The 999-step
# time limit is treated as terminal (the default), as the paper's authors did: it learns far better
# here (docs/reproduction.md).
MountainCarContinuous-v0:
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  actor_learning_rate: !!float 0.00259986294
  critic_learning_rate: !!float 0.001125209337
  td_lambda: !!float 0.5306405172
  bootstrap_time_limits: False

# Pendulum-v1: the best genome of one GEGA study (docs/zoo.md#pendulum-tuning): population 8, 20
# generations, 2 learning runs of 50 episodes (10,000 steps) per genome; its mean return per episode was
# -1163, so nothing learned at that budget. The 200-step limit only cuts the task short: bootstrap.
Pendulum-v1:
  n_timesteps: !!float 2e4
  policy: 'MlpPolicy'
  actor_learning_rate: !!float 7.555759102e-06
  critic_learning_rate: !!float 0.0001298482515
  td_lambda: !!float 0.8764842308
  bootstrap_time_limits: True
