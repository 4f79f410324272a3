"""Train TOCLA on MountainCarContinuous-v0, use it, save it and load it back."""

import gymnasium as gym

from sb3_tocla import TOCLA

env = gym.make("MountainCarContinuous-v0")
model = TOCLA("MlpPolicy", env, seed=0, verbose=1)
model.learn(total_timesteps=20_000, progress_bar=True)
obs, _ = env.reset(seed=0)
action, _ = model.predict(obs, deterministic=True)
model.save("tocla_mcc")
model = TOCLA.load("tocla_mcc", env=env)
print("action in the first state:", action)
