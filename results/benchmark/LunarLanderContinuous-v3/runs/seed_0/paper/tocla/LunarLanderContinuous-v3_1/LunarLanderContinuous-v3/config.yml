!!python/object/apply:collections.OrderedDict
- - - n_timesteps
    - 500000.0
  - - policy
    - MlpPolicy
