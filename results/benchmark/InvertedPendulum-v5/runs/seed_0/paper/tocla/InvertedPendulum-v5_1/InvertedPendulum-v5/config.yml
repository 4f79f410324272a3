!!python/object/apply:collections.OrderedDict
- - - n_timesteps
    - 100000.0
  - - policy
    - MlpPolicy
