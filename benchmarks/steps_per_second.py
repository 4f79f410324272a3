"""Learning steps per second of each algorithm next to SB3's A2C(n_steps=1) and SAC(train_freq=1), in one process.

Same 400-300 networks, one torch thread, MountainCarContinuous-v0, through the public ``learn()``
with each algorithm's defaults. The machines are noisy: every model is timed in several interleaved
rounds and the table gives the median steps/s and the median of the per-round ratios to A2C.
``--autograd`` adds each algorithm with ``fast_updates=False`` (autograd and ``torch.optim.Adam``,
the path before the compiled updates). ``--recipe`` adds each algorithm with ``recipe="streaming"``
(128-128 networks with layer norm, ObGD, running normalisation) and StreamAC.

    python benchmarks/steps_per_second.py --steps 3000 --rounds 5 --autograd --recipe --output steps_per_second.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
import torch

torch.set_num_threads(1)

from stable_baselines3 import A2C, SAC  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402

from sb3_tocla import AC, CACLA, FAC, TOCLA, StreamAC  # noqa: E402

ENV_ID = "MountainCarContinuous-v0"
NET = [400, 300]


def make_models(autograd: bool, recipe: bool = False, ours_only: bool = False, n_envs: int = 1) -> dict[str, object]:
    env = make_vec_env(ENV_ID, n_envs=n_envs, seed=0) if n_envs > 1 else ENV_ID
    models: dict[str, object] = {}
    if not ours_only:
        models["A2C(n_steps=1)"] = A2C("MlpPolicy", env, n_steps=1, seed=0, policy_kwargs=dict(net_arch=dict(pi=NET, vf=NET)))
        # learning_starts=0: every timed step trains, as ours do
        models["SAC(train_freq=1)"] = SAC(
            "MlpPolicy", env, train_freq=1, learning_starts=0, seed=0, policy_kwargs=dict(net_arch=dict(pi=NET, qf=NET))
        )
    for algo in (AC, CACLA, FAC, TOCLA):
        models[algo.__name__] = algo("MlpPolicy", env, seed=0)
    if autograd:
        for algo in (AC, CACLA, FAC, TOCLA):
            models[f"{algo.__name__} (autograd)"] = algo("MlpPolicy", env, seed=0, policy_kwargs=dict(fast_updates=False))
    if recipe:
        for algo in (AC, CACLA, FAC, TOCLA):
            models[f"{algo.__name__} (recipe)"] = algo("MlpPolicy", env, seed=0, recipe="streaming")
        if n_envs == 1:  # StreamAC's traces follow one stream
            models["StreamAC"] = StreamAC("MlpPolicy", env, seed=0)
    return models


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=2000, help="steps per timed learn() call")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--autograd", action="store_true", help="also time each algorithm with fast_updates=False")
    parser.add_argument(
        "--recipe", action="store_true", help="also time each algorithm with the streaming recipe, and StreamAC"
    )
    parser.add_argument("--ours-only", action="store_true", help="leave out A2C and SAC (ratios then to the first model)")
    parser.add_argument("--n-envs", type=int, default=1, help="environments per model (steps/s counts all of them)")
    parser.add_argument("--output", default=None, help="JSON file for the figures")
    args = parser.parse_args()

    models = make_models(args.autograd, args.recipe, args.ours_only, args.n_envs)
    for model in models.values():  # warm-up: first episode, allocator, Adam state
        model.learn(200)
    rates: dict[str, list[float]] = {name: [] for name in models}
    for _ in range(args.rounds):
        for name, model in models.items():
            start = time.perf_counter()
            model.learn(args.steps, reset_num_timesteps=False)
            rates[name].append(args.steps / (time.perf_counter() - start))
    baseline_name = next(iter(rates))  # A2C, or the first of ours with --ours-only
    baseline = np.array(rates[baseline_name])
    rows = []
    print(f"{'algorithm':24s} {'steps/s':>9s} {'x ' + baseline_name[:5]:>7s}")
    for name, values in rates.items():
        ratio = float(np.median(np.array(values) / baseline))
        rows.append(
            dict(
                algorithm=name,
                steps_per_second=float(np.median(values)),
                ratio_to_a2c=ratio,
                ratio_to=baseline_name,
                rounds=values,
            )
        )
        print(f"{name:24s} {np.median(values):9.0f} {ratio:7.2f}")
    if args.output:
        import numba

        info = dict(
            cpu=_cpu(),
            machine=platform.machine(),
            python=platform.python_version(),
            torch=torch.__version__,
            numba=numba.__version__,
            threads=torch.get_num_threads(),
        )
        with open(args.output, "w") as f:
            json.dump(dict(info=info, steps=args.steps, rounds=args.rounds, results=rows), f, indent=1)


if __name__ == "__main__":
    main()
