# StreamAC: the RL Baselines3 Zoo's hyper-parameters (python -m sb3_tocla.zoo train --algo stream_ac --env ENV).
# Every constructor argument of the class can be given here; the others keep their defaults.

# The continuous-control suite (docs/benchmark.md): one setting for every task, the streaming recipe
# (built into StreamAC)
# with sb3-contrib's time feature on the observation; a time-limit truncation is terminal (the
# default), which the time feature makes a state of the task. n_timesteps is the suite's budget, or
# 3 million steps on Hopper-v5 and Walker2d-v5, where the benchmark follows the curves further.
Pendulum-v1:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
InvertedPendulum-v5:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
InvertedDoublePendulum-v5:
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
LunarLanderContinuous-v3:
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
BipedalWalker-v3:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
Hopper-v5:
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
Walker2d-v5:
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
HalfCheetah-v5:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
Ant-v5:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper

# stream AC(lambda)'s own terms (sb3_tocla.zoo.suite.REFERENCE_TERMS): the v4 tasks of its reference
# figures, the 2 million steps of its script
Hopper-v4:
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
Walker2d-v4:
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  env_wrapper:
    - sb3_contrib.common.wrappers.TimeFeatureWrapper
