"""How close ``learn()`` with the paper's defaults comes to the floor its kernels set, in one process.

Three measurements, interleaved in rounds (the machines are noisy: medians, and ratios per round):

- **memory bandwidth** of one core: a compiled sum over a float32 array that fits in L2 (1 MiB)
  and over one that does not (64 MiB), and a compiled ``a += s * b`` (read and write) beyond L2;
- **the kernels alone**: each algorithm's learner calls (``means``, ``values``, ``critic_step``,
  ``actor_step``, ``score_step``, the same arguments in the same order) recorded during a real
  ``learn()`` of the Python loop on MountainCarContinuous-v0, then replayed with no environment and
  no loop around them: the steps/s that the compiled updates allow by themselves;
- **learn()**: the same model learning on (the default 400-300 networks, Adam, compiled updates).

The ratio learn() / kernels alone says how much of a step the kernels are. ``--recipe`` does the same
for the five algorithms with the streaming recipe (128-128, layer norm, ObGD, running normalisation;
``--env`` chooses the task): there the kernels are small and the rest of the step is the Python loop
and the environment.

    python benchmarks/memory_floor.py --steps 3000 --rounds 3 --output benchmarks/results/memory_floor.json
    python benchmarks/memory_floor.py --recipe --env HalfCheetah-v5 --output benchmarks/results/recipe_floor.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numba
import numpy as np
import torch

torch.set_num_threads(1)

from sb3_tocla import AC, CACLA, FAC, TOCLA, StreamAC  # noqa: E402
from sb3_tocla.common import online  # noqa: E402

ENV_ID = "MountainCarContinuous-v0"
CALLS = ("means", "values", "critic_step", "actor_step", "score_step")


@numba.njit(cache=True, fastmath=True)
def _read_fast(a, repeats):  # pragma: no cover - compiled (fast-math: vector loads)
    total = np.float32(0.0)
    for _ in range(repeats):
        for i in range(a.size):
            total += a[i]
    return total


@numba.njit(cache=True, fastmath=True)
def _axpy(a, b, s, repeats):  # pragma: no cover - compiled
    for _ in range(repeats):
        for i in range(a.size):
            a[i] += s * b[i]


def bandwidth() -> dict[str, float]:
    """GB/s of a read in L2, a read beyond it, and a read plus write beyond it."""
    small = np.ones(1 << 18, np.float32)  # 1 MiB
    large = np.ones(1 << 24, np.float32)  # 64 MiB
    other = np.ones_like(large)
    rates = {}
    for name, run, nbytes in (
        ("read, 1 MiB (L2)", lambda: _read_fast(small, 64), 64 * small.nbytes),
        ("read, 64 MiB", lambda: _read_fast(large, 2), 2 * large.nbytes),
        ("read + write, 64 MiB", lambda: _axpy(large, other, np.float32(1e-9), 2), 2 * 3 * large.nbytes),
    ):
        run()  # compiled, and the arrays touched
        start = time.perf_counter()
        run()
        rates[name] = nbytes / (time.perf_counter() - start) / 1e9
    return rates


class Recorder:
    """Wrap each learner that learn() makes so that its calls are recorded (the arguments copied)."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple]] = []
        self.learner = None
        self._make = online.make_learner

    def __enter__(self) -> Recorder:
        depth = [0]  # only the loop's own calls: a score step that calls actor_step is one call

        def make(policy, trace_decay=0.0):
            learner, reason = self._make(policy, trace_decay)
            self.learner = learner
            for name in CALLS:
                method = getattr(learner, name)

                def recorded(*args, _method=method, _name=name):
                    if depth[0] == 0:
                        self.calls.append((_name, tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)))
                    depth[0] += 1
                    try:
                        return _method(*args)
                    finally:
                        depth[0] -= 1

                setattr(learner, name, recorded)
            return learner, reason

        online.make_learner = make
        return self

    def __exit__(self, *exc) -> None:
        online.make_learner = self._make


def record(algo, steps: int, env_id: str = ENV_ID, recipe: bool = False):
    """A model after a warm-up, its learner, and the learner calls of ``steps`` steps of its learn()."""
    kwargs = dict(recipe="streaming") if recipe and algo is not StreamAC else {}
    model = algo("MlpPolicy", env_id, seed=0, **kwargs)
    model.learn(300)
    model.use_fused_step = False  # the Python loop calls the learner (the compiled step calls the same kernels)
    with Recorder() as recorder:
        model.learn(steps, reset_num_timesteps=False)
    model.use_fused_step = True
    learner = recorder.learner
    for name in CALLS:  # the learner's own methods again
        learner.__dict__.pop(name, None)
    return model, learner, recorder.calls


def replay(learner, calls) -> float:
    """Seconds to make the recorded calls again, on the learner's own kernels."""
    methods = {name: getattr(learner, name) for name in CALLS}
    start = time.perf_counter()
    for name, args in calls:
        methods[name](*args)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--recipe", action="store_true", help="the streaming recipe's models, and StreamAC")
    parser.add_argument("--env", default=ENV_ID)
    parser.add_argument("--output", default=None, help="JSON file for the figures")
    args = parser.parse_args()

    algos = (AC, CACLA, FAC, TOCLA, StreamAC) if args.recipe else (AC, CACLA, FAC, TOCLA)
    subjects = {algo.__name__: record(algo, args.steps, args.env, args.recipe) for algo in algos}
    bandwidths: dict[str, list[float]] = {}
    learn_rates: dict[str, list[float]] = {name: [] for name in subjects}
    kernel_rates: dict[str, list[float]] = {name: [] for name in subjects}
    for _ in range(args.rounds):
        for name, rate in bandwidth().items():
            bandwidths.setdefault(name, []).append(rate)
        for name, (model, learner, calls) in subjects.items():
            with online.flush_denormals():  # as learn() runs its kernels
                kernel_rates[name].append(args.steps / replay(learner, calls))
            start = time.perf_counter()
            model.learn(args.steps, reset_num_timesteps=False)
            learn_rates[name].append(args.steps / (time.perf_counter() - start))
    print("memory bandwidth of one core (GB/s):")
    for name, rates in bandwidths.items():
        print(f"  {name:24s} {np.median(rates):6.1f}")
    print(f"\n{'algorithm':10s} {'kernels alone':>14s} {'learn()':>9s} {'learn()/kernels':>16s}  (steps/s)")
    rows = []
    for name in subjects:
        ratio = float(np.median(np.array(learn_rates[name]) / np.array(kernel_rates[name])))
        kernels, learn = float(np.median(kernel_rates[name])), float(np.median(learn_rates[name]))
        counts = {call: sum(c[0] == call for c in subjects[name][2]) / args.steps for call in CALLS}
        rows.append(dict(algorithm=name, kernels_alone=kernels, learn=learn, ratio=ratio, calls_per_step=counts))
        print(f"{name:10s} {kernels:14.0f} {learn:9.0f} {ratio:16.2f}")
    if args.output:
        info = dict(python=platform.python_version(), torch=torch.__version__, numba=numba.__version__)
        bw = {name: float(np.median(rates)) for name, rates in bandwidths.items()}
        with open(args.output, "w") as f:
            settings = dict(env=args.env, recipe=args.recipe, steps=args.steps, rounds=args.rounds)
            json.dump(dict(info=info, settings=settings, bandwidth_gb_s=bw, results=rows), f, indent=1)


if __name__ == "__main__":
    main()
