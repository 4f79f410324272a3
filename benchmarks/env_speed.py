"""The streaming recipe's learning speed next to the environment's own, in one process.

For each task, interleaved rounds time:

- the bare environment: ``make_vec_env(env_id, n_envs=1)``, random actions, no normalisation (the
  baseline of goal 1), and the same env under SB3's ``VecNormalize``;
- ``learn()`` of AC, CACLA, FAC, TOCLA with ``recipe="streaming"`` and StreamAC, normalisation
  included (the compiled step), and each again with ``use_fused_step = False`` (the Python loop
  around the same compiled learner);
- with ``--autograd``, each of them with ``fast_updates=False`` (autograd and ObGD's Python step),
  and SB3's ``A2C(n_steps=1)`` with the same 128-128 networks (goal 2), for fewer steps (they are
  slow; steps/s does not depend on the count once warm).

One torch thread. The machines are noisy: the table gives medians over rounds, and each ratio is the
median of the per-round ratios to the bare env's rate of the same round (for the Python-loop,
autograd and A2C rows: to the compiled model's rate, TOCLA's for A2C).

    python benchmarks/env_speed.py --envs HalfCheetah-v5 Hopper-v5 Pendulum-v1 --rounds 3 --autograd \
        --output benchmarks/results/env_speed.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from collections.abc import Callable

import numpy as np
import torch

torch.set_num_threads(1)

from stable_baselines3 import A2C  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.vec_env import VecEnv, VecNormalize  # noqa: E402
from steps_per_second import _cpu  # noqa: E402  (this folder's script: the machine's CPU name)

from sb3_tocla import AC, CACLA, FAC, TOCLA, StreamAC  # noqa: E402

ALGORITHMS = {"AC": AC, "CACLA": CACLA, "FAC": FAC, "TOCLA": TOCLA, "StreamAC": StreamAC}
NET = [128, 128]


def _random_steps(env: VecEnv, seed: int) -> Callable[[int], None]:
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    env.reset()

    def run(steps: int) -> None:
        for _ in range(steps):
            env.step(rng.uniform(low, high, (1, *low.shape)).astype(np.float32))

    return run


def _learning(model) -> Callable[[int], None]:
    def run(steps: int) -> None:
        model.learn(steps, reset_num_timesteps=False)

    return run


def contenders(env_id: str, autograd: bool) -> dict[str, tuple[Callable[[int], None], str | None, bool]]:
    """Each timed thing: (run n steps, the name of its baseline, whether it is slow)."""
    runs: dict[str, tuple[Callable[[int], None], str | None, bool]] = {
        "env": (_random_steps(make_vec_env(env_id, n_envs=1, seed=0), 0), None, False),
        "env + VecNormalize": (_random_steps(VecNormalize(make_vec_env(env_id, n_envs=1, seed=0)), 0), "env", False),
    }
    for name, algo in ALGORITHMS.items():
        kwargs = {} if algo is StreamAC else dict(recipe="streaming")
        runs[name] = (_learning(algo("MlpPolicy", make_vec_env(env_id, n_envs=1, seed=0), seed=0, **kwargs)), "env", False)
    for name, algo in ALGORITHMS.items():  # the same without the compiled step
        kwargs = {} if algo is StreamAC else dict(recipe="streaming")
        model = algo("MlpPolicy", make_vec_env(env_id, n_envs=1, seed=0), seed=0, **kwargs)
        model.use_fused_step = False
        runs[f"{name} (Python loop)"] = (_learning(model), name, False)
    if autograd:
        for name, algo in ALGORITHMS.items():
            kwargs = {} if algo is StreamAC else dict(recipe="streaming")
            model = algo(
                "MlpPolicy", make_vec_env(env_id, n_envs=1, seed=0), seed=0, policy_kwargs=dict(fast_updates=False), **kwargs
            )
            runs[f"{name} (autograd)"] = (_learning(model), name, True)
        a2c = A2C(
            "MlpPolicy",
            make_vec_env(env_id, n_envs=1, seed=0),
            n_steps=1,
            seed=0,
            policy_kwargs=dict(net_arch=dict(pi=NET, vf=NET)),
        )
        runs["A2C(n_steps=1) 128-128"] = (_learning(a2c), "TOCLA", True)
    return runs


def measure(env_id: str, steps: int, slow_steps: int, rounds: int, autograd: bool) -> list[dict]:
    runs = contenders(env_id, autograd)
    for run, _, _ in runs.values():  # warm-up: compiled kernels loaded, first episode
        run(300)
    rates: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(rounds):
        for name, (run, _, slow) in runs.items():
            n = slow_steps if slow else steps
            start = time.perf_counter()
            run(n)
            rates[name].append(n / (time.perf_counter() - start))
    rows = []
    for name, (_, baseline, _) in runs.items():
        values = np.array(rates[name])
        ratio = None if baseline is None else float(np.median(values / np.array(rates[baseline])))
        rows.append(
            dict(name=name, steps_per_second=float(np.median(values)), baseline=baseline, ratio=ratio, rounds=list(values))
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["HalfCheetah-v5", "Hopper-v5", "Pendulum-v1"])
    parser.add_argument("--steps", type=int, default=3000, help="steps per timed call")
    parser.add_argument("--slow-steps", type=int, default=500, help="steps per timed call of the autograd and A2C rows")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--autograd", action="store_true", help="also time fast_updates=False and A2C(n_steps=1)")
    parser.add_argument("--output", default=None, help="JSON file for the figures")
    args = parser.parse_args()

    results = {}
    for env_id in args.envs:
        rows = measure(env_id, args.steps, args.slow_steps, args.rounds, args.autograd)
        results[env_id] = rows
        print(f"\n{env_id}\n{'':26s} {'steps/s':>9s}  ratio")
        for row in rows:
            ratio = "" if row["ratio"] is None else f"{row['ratio']:.2f} x {row['baseline']}"
            print(f"{row['name']:26s} {row['steps_per_second']:9.0f}  {ratio}")
    if args.output:
        import numba

        info = dict(cpu=_cpu(), python=platform.python_version(), torch=torch.__version__, numba=numba.__version__)
        settings = dict(steps=args.steps, slow_steps=args.slow_steps, rounds=args.rounds)
        with open(args.output, "w") as f:
            json.dump(dict(info=info, settings=settings, results=results), f, indent=1)


if __name__ == "__main__":
    main()
