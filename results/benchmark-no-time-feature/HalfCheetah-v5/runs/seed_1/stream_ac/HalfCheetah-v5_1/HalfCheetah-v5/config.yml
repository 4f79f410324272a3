!!python/object/apply:collections.OrderedDict
- - - env_wrapper
    - null
  - - n_timesteps
    - 1000000.0
  - - policy
    - MlpPolicy
