"""
Compile the package's numba kernels ahead of a first ``learn()``: ``python -m sb3_tocla.warmup``.

The compiled updates are compiled by numba at their first call and cached on disk (numba's cache:
``NUMBA_CACHE_DIR``, by default next to the package's files), so the first ``learn()`` of a
configuration on a machine waits for the compilation: some 10 s with the paper's settings and 40
to 50 s with the streaming recipe here (``docs/performance.md``), and later processes load it in
a fraction of a second. This command pays that once, ahead of time: after installing the package,
in a container's build step, before a live session on a device. Each algorithm learns a few
hundred steps of Pendulum-v1 with the paper's settings and with the recipe, with one env (the
compiled step) and with two (the Python loop; StreamAC learns from one env only), and acts once
with ``predict()``.

What numba compiles depends on the types the kernels see, not on the task: the observations'
dtype (float32 for gymnasium's tasks; float64 behind some wrappers) and the networks' depth (how
many layers, not how wide). The warm-up compiles those of the defaults (float32, two hidden
layers); another depth or dtype compiles its own kernels at its first ``learn()``.

    python -m sb3_tocla.warmup                      # everything: about 2 minutes of one core here
    python -m sb3_tocla.warmup --algos TOCLA --settings recipe
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import numba.core.registry

SETTINGS = ("paper", "recipe")
ALGORITHMS = ("AC", "CACLA", "FAC", "TOCLA", "StreamAC")
ENV_ID = "Pendulum-v1"
# steps of each learn(): more than one episode of Pendulum-v1 (200 steps) in every env, so that the
# episode-end paths (the K-bounded return's flush, the traces' reset) are compiled too
STEPS_PER_ENV = 250


def compilations() -> int:
    """
    How many kernels of the package this process has compiled rather than loaded from numba's cache.

    :return: the count of (kernel, signature) compilations so far
    """
    total = 0
    for name, module in list(sys.modules.items()):
        if not (name == "sb3_tocla" or name.startswith("sb3_tocla.")) or module is None:
            continue
        for value in vars(module).values():
            kernels = value.values() if isinstance(value, dict) else (value,)
            for kernel in kernels:
                if isinstance(kernel, numba.core.registry.CPUDispatcher):
                    total += sum(kernel.stats.cache_misses.values())
    return total


def warm_up(
    algos: Sequence[str] = ALGORITHMS, settings: Sequence[str] = SETTINGS, verbose: int = 1
) -> list[tuple[str, str, int, int, float]]:
    """
    Compile (or load) the kernels of each algorithm and setting, as their first ``learn()`` would.

    :param algos: class names among :data:`ALGORITHMS` (StreamAC has the recipe only)
    :param settings: among :data:`SETTINGS`: ``"paper"`` (the constructor's defaults) and ``"recipe"``
        (``recipe="streaming"``)
    :param verbose: 1 prints a line per configuration, 0 nothing
    :return: per configuration (algorithm, setting, n_envs): its compilations and seconds
    """
    unknown = [a for a in algos if a not in ALGORITHMS]
    if unknown:
        raise ValueError(f"algos must be among {list(ALGORITHMS)}, got {unknown}")
    unknown = [s for s in settings if s not in SETTINGS]
    if unknown:
        raise ValueError(f"settings must be among {list(SETTINGS)}, got {unknown}")
    import torch as th
    from stable_baselines3.common.env_util import make_vec_env

    import sb3_tocla

    threads = th.get_num_threads()
    th.set_num_threads(1)  # restored below: the kernels are single-threaded, torch's pool would only compete
    done = []
    try:
        for algo in algos:
            for setting in settings:
                if algo == "StreamAC" and setting == "paper":
                    continue  # StreamAC is the recipe's algorithm: it has no paper settings
                kwargs = {} if algo == "StreamAC" or setting == "paper" else dict(recipe="streaming")
                for n_envs in (1,) if algo == "StreamAC" else (1, 2):  # StreamAC's traces follow one stream
                    started, before = time.perf_counter(), compilations()
                    env = make_vec_env(ENV_ID, n_envs=n_envs, seed=0)
                    model = getattr(sb3_tocla, algo)("MlpPolicy", env, seed=0, **kwargs)
                    model.learn(STEPS_PER_ENV * n_envs)
                    model.predict(env.reset(), deterministic=True)
                    env.close()
                    row = (algo, setting, n_envs, compilations() - before, time.perf_counter() - started)
                    done.append(row)
                    if verbose:
                        print(f"{algo:<9} {setting:<7} {n_envs} env{'s' if n_envs > 1 else ' '}: "
                              f"{row[3]:3d} kernels compiled, {row[4]:5.1f} s", flush=True)  # fmt: skip
    finally:
        th.set_num_threads(threads)
    return done


def main(argv: Sequence[str] | None = None) -> int:
    """
    The command line: ``python -m sb3_tocla.warmup [--algos ...] [--settings ...]``.

    :param argv: the arguments (``sys.argv[1:]`` when None)
    :return: the exit status
    """
    parser = argparse.ArgumentParser(prog="python -m sb3_tocla.warmup", description=__doc__.split("\n\n")[0].strip(" \n"))
    parser.add_argument("--algos", nargs="+", choices=ALGORITHMS, default=list(ALGORITHMS))
    parser.add_argument("--settings", nargs="+", choices=SETTINGS, default=list(SETTINGS))
    parser.add_argument("--quiet", action="store_true", help="print only the summary line")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    done = warm_up(args.algos, args.settings, verbose=0 if args.quiet else 1)
    compiled = sum(row[3] for row in done)
    print(f"warm-up: {len(done)} configurations, {compiled} kernels compiled, in {time.perf_counter() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
