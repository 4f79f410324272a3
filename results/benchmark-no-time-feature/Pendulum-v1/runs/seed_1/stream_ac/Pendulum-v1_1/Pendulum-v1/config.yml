!!python/object/apply:collections.OrderedDict
- - - env_wrapper
    - null
  - - n_timesteps
    - 100000.0
  - - policy
    - MlpPolicy
