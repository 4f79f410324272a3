# FAC with the paper's settings (its class defaults: Table III, the 400-300 networks, Adam) on the
# continuous-control suite: the benchmark's "before" rows (docs/benchmark.md). Train one with
# python -m sb3_tocla.zoo train --algo fac --env ENV --conf-file sb3_tocla/zoo/hyperparams/paper/fac.yml
Pendulum-v1:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
InvertedPendulum-v5:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
InvertedDoublePendulum-v5:
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
LunarLanderContinuous-v3:
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
BipedalWalker-v3:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
Hopper-v5:
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
Walker2d-v5:
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
HalfCheetah-v5:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
Ant-v5:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
