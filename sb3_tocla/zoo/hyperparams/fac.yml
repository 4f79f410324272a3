# FAC: the RL Baselines3 Zoo's hyper-parameters (python -m sb3_tocla.zoo train --algo fac --env ENV).
# Every constructor argument of the class can be given here; the others keep their defaults.

# The paper's benchmark. Its Table III values (the class defaults, written out), 50,000 steps:
# about the paper's 150 episodes, whose median length was 34,000 to 41,000 steps here. The 999-step
# time limit is treated as terminal (the default), as the paper's authors did: it learns far better
# here (docs/reproduction.md).
MountainCarContinuous-v0:
  n_timesteps: !!float 5e4
  policy: 'MlpPolicy'
  actor_learning_rate: !!float 0.001369217032
  critic_learning_rate: !!float 0.001266006463
  td_lambda: !!float 0.0413122279
  bootstrap_time_limits: False

# The continuous-control suite (docs/benchmark.md): one setting for every task, the streaming recipe
# (recipe: 'streaming', docs/streaming.md)
# with sb3-contrib's time feature on the observation; a time-limit truncation is terminal (the
# default), which the time feature makes a state of the task. n_timesteps is the suite's budget, or
# 3 million steps on Hopper-v5 and Walker2d-v5, where the benchmark follows the curves further.
Pendulum-v1:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  recipe: 'streaming'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
InvertedPendulum-v5:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  recipe: 'streaming'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
InvertedDoublePendulum-v5:
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  recipe: 'streaming'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
LunarLanderContinuous-v3:
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  recipe: 'streaming'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
BipedalWalker-v3:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  recipe: 'streaming'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
Hopper-v5:
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  recipe: 'streaming'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
Walker2d-v5:
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  recipe: 'streaming'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
HalfCheetah-v5:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  recipe: 'streaming'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
Ant-v5:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  recipe: 'streaming'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
