!!python/object/apply:collections.OrderedDict
- - - env_wrapper
    - null
  - - n_timesteps
    - 300000.0
  - - policy
    - MlpPolicy
