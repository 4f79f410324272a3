"""Where a learning step's time goes: ``learn()`` with the compiled kernels and the env step timed.

Each kernel call of :mod:`sb3_tocla.common.fast_mlp`, ``DummyVecEnv.step_wait`` and the loop's
``_online_step`` and ``_update_round`` are wrapped with a timer (which adds well under a microsecond per
call), then one model learns for ``--steps`` steps after a warm-up. Prints microseconds per step.

    python benchmarks/step_profile.py --algo TOCLA --steps 5000
"""

from __future__ import annotations

import argparse
import collections
import time

import torch

torch.set_num_threads(1)

from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

import sb3_tocla  # noqa: E402
from sb3_tocla.common import fast_mlp, online  # noqa: E402

TIMED = [
    (fast_mlp, "_predict", "forward passes (kernel)"),
    (fast_mlp, "_train_value", "critic backward + Adam (kernel)"),
    (fast_mlp, "_train_mean", "actor backward + Adam (kernel)"),
    (DummyVecEnv, "step_wait", "DummyVecEnv.step_wait"),
    (online.OnlineActorCritic, "_update_round", "_update_round (the updates, Python included)"),
    (online.OnlineActorCritic, "_online_step", "_online_step (the whole step)"),
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="TOCLA", choices=["AC", "CACLA", "FAC", "TOCLA"])
    parser.add_argument("--steps", type=int, default=5000)
    args = parser.parse_args()

    model = getattr(sb3_tocla, args.algo)("MlpPolicy", "MountainCarContinuous-v0", seed=0)
    model.learn(500)  # warm-up: compiled kernels loaded, Adam state created
    seconds: dict[str, float] = collections.defaultdict(float)
    calls: collections.Counter[str] = collections.Counter()

    def timed(function, label):
        def wrapper(*a, **k):
            start = time.perf_counter()
            try:
                return function(*a, **k)
            finally:
                seconds[label] += time.perf_counter() - start
                calls[label] += 1

        return wrapper

    for owner, name, label in TIMED:
        setattr(owner, name, timed(getattr(owner, name), label))
    start = time.perf_counter()
    model.learn(args.steps, reset_num_timesteps=False)
    total = time.perf_counter() - start
    print(f"{args.algo}: {args.steps / total:.0f} steps/s")
    for _, _, label in TIMED:
        print(f"  {label:40s} {seconds[label] / args.steps * 1e6:7.1f} us/step ({calls[label]} calls)")


if __name__ == "__main__":
    main()
