"""
Milliseconds per environment step of SB3's SAC, TD3, PPO and A2C with the Zoo's
MountainCarContinuous-v0 settings, next to TOCLA's defaults, one after the other in one process with
one torch thread (the cost behind the comparison's wall times, docs/comparison.md).

    python benchmarks/zoo_step_costs.py sac td3 ppo a2c tocla
"""

import sys
import time

import numpy as np
import torch
from stable_baselines3 import A2C, PPO, SAC, TD3
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.vec_env import VecNormalize

from sb3_tocla import TOCLA

ENV = "MountainCarContinuous-v0"


def timed(name: str, model, steps: int) -> None:
    start = time.perf_counter()
    model.learn(steps)
    elapsed = time.perf_counter() - start
    print(f"{name}: {steps} steps in {elapsed:.1f} s, {1000 * elapsed / steps:.3f} ms/step", flush=True)


def main(which: list[str]) -> None:
    torch.set_num_threads(1)
    if "sac" in which:
        sac = SAC(
            "MlpPolicy", ENV, learning_rate=3e-4, buffer_size=50_000, batch_size=512, ent_coef=0.1, train_freq=32,
            gradient_steps=32, gamma=0.9999, tau=0.01, learning_starts=0, use_sde=True,
            policy_kwargs=dict(log_std_init=-3.67, net_arch=[64, 64], use_expln=True),
        )  # fmt: skip
        timed("SAC", sac, 3200)
    if "td3" in which:
        noise = OrnsteinUhlenbeckActionNoise(np.zeros(1), 0.5 * np.ones(1))
        net = dict(net_arch=[400, 300])
        td3 = TD3("MlpPolicy", ENV, action_noise=noise, learning_rate=1e-3, batch_size=256, policy_kwargs=net)
        timed("TD3", td3, 2000)
    if "ppo" in which:
        ppo = PPO(
            "MlpPolicy", VecNormalize(make_vec_env(ENV, 1), gamma=0.9999), batch_size=256, n_steps=8, gamma=0.9999,
            learning_rate=7.77e-5, ent_coef=0.00429, clip_range=0.1, n_epochs=10, gae_lambda=0.9, max_grad_norm=5,
            vf_coef=0.19, use_sde=True, policy_kwargs=dict(log_std_init=-3.29, ortho_init=False),
        )  # fmt: skip
        timed("PPO", ppo, 2000)
    if "a2c" in which:
        env = VecNormalize(make_vec_env(ENV, 4))
        a2c = A2C("MlpPolicy", env, n_steps=100, ent_coef=0.0, use_sde=True, sde_sample_freq=16,
                  policy_kwargs=dict(log_std_init=0.0, ortho_init=False))  # fmt: skip
        timed("A2C", a2c, 8000)
    if "tocla" in which:
        timed("TOCLA", TOCLA("MlpPolicy", ENV), 8000)


if __name__ == "__main__":
    main(sys.argv[1:] or ["sac", "td3", "ppo", "a2c", "tocla"])
