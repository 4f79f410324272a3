!!python/object/apply:collections.OrderedDict
- - - n_timesteps
    - 300000.0
  - - policy
    - MlpPolicy
