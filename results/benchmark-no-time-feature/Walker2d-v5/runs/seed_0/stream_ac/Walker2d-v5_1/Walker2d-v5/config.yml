!!python/object/apply:collections.OrderedDict
- - - env_wrapper
    - null
  - - n_timesteps
    - 3000000.0
  - - policy
    - MlpPolicy
