# SB3's SAC with the RL Baselines3 Zoo's own hyper-parameters (rl_zoo3 2.9.2, its
# hyperparams/sac.yml) for the MuJoCo v4 tasks, under the v5 tasks' names: the Zoo has no v5 entries.
# The benchmark's comparison reads this file for these tasks (docs/benchmark.md).
Hopper-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000
Walker2d-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000
HalfCheetah-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000
Ant-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000
