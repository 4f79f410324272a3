!!python/object/apply:collections.OrderedDict
- - - callback
    - - sb3_tocla.zoo.callbacks.StopTrainingAfter:
          seconds: 615.0
          verbose: 1
  - - learning_starts
    - 10000
  - - n_timesteps
    - 1000000.0
  - - policy
    - MlpPolicy
