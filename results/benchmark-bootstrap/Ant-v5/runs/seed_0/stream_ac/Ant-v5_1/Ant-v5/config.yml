!!python/object/apply:collections.OrderedDict
- - - bootstrap_time_limits
    - true
  - - env_wrapper
    - - sb3_contrib.common.wrappers.TimeFeatureWrapper
  - - n_timesteps
    - 1000000.0
  - - policy
    - MlpPolicy
