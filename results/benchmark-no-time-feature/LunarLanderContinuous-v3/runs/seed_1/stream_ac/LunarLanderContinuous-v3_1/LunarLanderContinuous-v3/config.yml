!!python/object/apply:collections.OrderedDict
- - - env_wrapper
    - null
  - - n_timesteps
    - 500000.0
  - - policy
    - MlpPolicy
