"""Actor saturation on HalfCheetah-v5: how often the deterministic action sits at the bounds, and what it costs.

TOCLA under three settings: the paper's (400-300, Adam, tanh-squashed mean), the streaming recipe
with a tanh-squashed mean (``squash_mean=True``: the bounded step alone), and the recipe as it is
(an affine mean, actions clipped). At 20k, 50k and 100k steps: the fraction of action components
with |a| > 0.99 of the box's half range over one deterministic episode, and the deterministic
return over 3 episodes (separate env, frozen statistics). Seeds given on the command line; one
process per seed; results in a JSON file.

    python benchmarks/saturation.py --seeds 0 1 --workers 2 --output benchmarks/results/saturation.json
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor

import numpy as np

CHECKPOINTS = (20_000, 50_000, 100_000)
SETTINGS = {
    "paper (tanh, Adam)": dict(),
    "recipe, tanh mean": dict(recipe="streaming", policy_kwargs=dict(squash_mean=True)),
    "recipe (affine mean, clipped)": dict(recipe="streaming"),
}


def one_seed(seed: int) -> dict[str, list[dict[str, float]]]:
    import torch

    torch.set_num_threads(1)
    from sb3_contrib.common.wrappers import TimeFeatureWrapper
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_tocla import TOCLA

    results: dict[str, list[dict[str, float]]] = {}
    for name, kwargs in SETTINGS.items():
        env = make_vec_env("HalfCheetah-v5", 1, seed=seed, wrapper_class=TimeFeatureWrapper)
        model = TOCLA("MlpPolicy", env, seed=seed, **kwargs)
        rows = []
        for k, checkpoint in enumerate(CHECKPOINTS):
            model.learn(checkpoint - model.num_timesteps, reset_num_timesteps=k == 0)
            eval_env = make_vec_env("HalfCheetah-v5", 1, seed=1000 + seed, wrapper_class=TimeFeatureWrapper)
            obs = eval_env.reset()
            saturated, returns, episode_return, actions = [], [], 0.0, 0
            while len(returns) < 3:
                action, _ = model.predict(obs, deterministic=True)
                if len(returns) == 0:
                    saturated.append(np.abs(action) > 0.99)  # HalfCheetah's box is [-1, 1]
                    actions += action.size
                obs, reward, done, _ = eval_env.step(action)
                episode_return += float(reward[0])
                if done[0]:
                    returns.append(episode_return)
                    episode_return = 0.0
            rows.append(
                dict(
                    steps=checkpoint,
                    saturated_fraction=float(np.sum(saturated) / actions),
                    return_mean=float(np.mean(returns)),
                )
            )
            print(seed, name, rows[-1], flush=True)
        results[name] = rows
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--output", default="saturation.json")
    args = parser.parse_args()
    with ProcessPoolExecutor(args.workers) as pool:
        per_seed = dict(zip(args.seeds, pool.map(one_seed, args.seeds), strict=True))
    summary = {}
    for name in SETTINGS:
        summary[name] = [
            dict(
                steps=checkpoint,
                saturated_fraction=float(np.mean([per_seed[s][name][k]["saturated_fraction"] for s in args.seeds])),
                return_mean=float(np.mean([per_seed[s][name][k]["return_mean"] for s in args.seeds])),
            )
            for k, checkpoint in enumerate(CHECKPOINTS)
        ]
    print(f"{'setting':32s} " + " ".join(f"{c // 1000:>4d}k: sat, return" for c in CHECKPOINTS))
    for name, rows in summary.items():
        print(f"{name:32s} " + " ".join(f"{r['saturated_fraction']:9.2f} {r['return_mean']:7.0f}" for r in rows))
    with open(args.output, "w") as f:
        json.dump(dict(seeds=args.seeds, per_seed=per_seed, summary=summary), f, indent=1)


if __name__ == "__main__":
    main()
