!!python/object/apply:collections.OrderedDict
- - - bootstrap_time_limits
    - true
  - - env_wrapper
    - null
  - - n_timesteps
    - 1000000.0
  - - policy
    - MlpPolicy
