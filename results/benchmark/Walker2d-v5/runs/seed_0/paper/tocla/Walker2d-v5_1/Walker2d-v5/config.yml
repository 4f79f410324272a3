!!python/object/apply:collections.OrderedDict
- - - n_timesteps
    - 3000000.0
  - - policy
    - MlpPolicy
