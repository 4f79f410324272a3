"""The cost of ``model.predict`` (what every evaluation step pays) before and after a change, in one process.

Per model: microseconds per ``predict(obs, deterministic=True)`` call on a one-env VecEnv's
observation, with the policy's own ``set_training_mode`` (after) and with SB3's
``BasePolicy.set_training_mode`` put back (before: ``nn.Module.train`` over every submodule at every
call), in interleaved rounds, next to the env's own step and to SB3's SAC and PPO (their policies
as SB3 ships them). The machines are noisy: the table gives medians over rounds and the median of
the per-round ratios after / before.

    python benchmarks/predict_speed.py --env Hopper-v5 --calls 2000 --rounds 7 --output predict_speed.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
import torch

torch.set_num_threads(1)

from stable_baselines3 import PPO, SAC  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.policies import BasePolicy  # noqa: E402

from sb3_tocla import TOCLA, StreamAC  # noqa: E402
from sb3_tocla.common.policies import OnlineActorCriticPolicy  # noqa: E402


def make_models(env_id: str) -> dict[str, object]:
    env = make_vec_env(env_id, n_envs=1, seed=0)
    models = {
        "TOCLA (recipe)": TOCLA("MlpPolicy", env, recipe="streaming", seed=0),
        "TOCLA (paper's 400-300)": TOCLA("MlpPolicy", env, seed=0),
        "StreamAC": StreamAC("MlpPolicy", env, seed=0),
        "SAC": SAC("MlpPolicy", env, seed=0),
        "PPO": PPO("MlpPolicy", env, seed=0),
    }
    for model in models.values():
        model.learn(200)  # through learn() once, as an evaluation during training sees the model
    return models


def time_predict(model, obs: np.ndarray, calls: int) -> float:
    model.predict(obs, deterministic=True)
    start = time.perf_counter()
    for _ in range(calls):
        model.predict(obs, deterministic=True)
    return (time.perf_counter() - start) / calls * 1e6


def time_env_step(env_id: str, calls: int) -> float:
    env = make_vec_env(env_id, n_envs=1, seed=1)
    env.reset()
    actions = np.stack([env.action_space.sample() for _ in range(calls)])[:, None]
    start = time.perf_counter()
    for action in actions:
        env.step(action)
    return (time.perf_counter() - start) / calls * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Hopper-v5")
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--output", default=None)
    args = parser.parse_args()

    models = make_models(args.env)
    obs = make_vec_env(args.env, n_envs=1, seed=2).reset()
    ours = OnlineActorCriticPolicy.set_training_mode
    times: dict[str, list[float]] = {}
    for _ in range(args.rounds):
        times.setdefault("env step", []).append(time_env_step(args.env, args.calls))
        for name, model in models.items():
            if isinstance(model.policy, OnlineActorCriticPolicy):
                for variant, method in (("before", BasePolicy.set_training_mode), ("after", ours)):
                    OnlineActorCriticPolicy.set_training_mode = method  # type: ignore[method-assign]
                    try:
                        times.setdefault(f"{name} {variant}", []).append(time_predict(model, obs, args.calls))
                    finally:
                        OnlineActorCriticPolicy.set_training_mode = ours  # type: ignore[method-assign]
            else:
                times.setdefault(name, []).append(time_predict(model, obs, args.calls))

    result = {
        "env": args.env,
        "calls": args.calls,
        "rounds": args.rounds,
        "machine": platform.processor() or platform.machine(),
    }
    rows = {}
    print(f"{args.env}: microseconds per call, median of {args.rounds} rounds of {args.calls}")
    print(f"{'':28s} {'before':>8s} {'after':>8s} {'after/before':>13s}")
    for name in models:
        if f"{name} before" in times:
            before, after = np.array(times[f"{name} before"]), np.array(times[f"{name} after"])
            ratio = float(np.median(after / before))
            rows[name] = {"before_us": float(np.median(before)), "after_us": float(np.median(after)), "ratio": ratio}
            print(f"{name:28s} {np.median(before):8.1f} {np.median(after):8.1f} {ratio:13.2f}")
        else:
            rows[name] = {"us": float(np.median(times[name]))}
            print(f"{name:28s} {'':8s} {np.median(times[name]):8.1f}")
    rows["env step"] = {"us": float(np.median(times["env step"]))}
    print(f"{'env step':28s} {'':8s} {np.median(times['env step']):8.1f}")
    result["predict"] = rows
    if args.output:
        with open(args.output, "w") as handle:
            json.dump(result, handle, indent=2)
            handle.write("\n")


if __name__ == "__main__":
    main()
