!!python/object/apply:collections.OrderedDict
- - - env_wrapper
    - - sb3_contrib.common.wrappers.TimeFeatureWrapper
  - - n_timesteps
    - 2000000.0
  - - policy
    - MlpPolicy
