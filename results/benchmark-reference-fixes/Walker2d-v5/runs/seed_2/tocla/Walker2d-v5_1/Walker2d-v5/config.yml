!!python/object/apply:collections.OrderedDict
- - - env_wrapper
    - - sb3_contrib.common.wrappers.TimeFeatureWrapper
  - - n_timesteps
    - 3000000.0
  - - policy
    - MlpPolicy
  - - policy_kwargs
    - raw_last_dims: 1
      sparse_rounding: up
  - - recipe
    - streaming
