"""
The continuous-control suite of docs/benchmark.md: nine standard tasks, each with its budget of
environment steps, its evaluation schedule and, where the field has one, the return that counts as
solved. Our hyper-parameter files (``sb3_tocla/zoo/hyperparams/``) hold one entry per task with the
streaming recipe, the same for every task; ``hyperparams/paper/`` holds the paper's settings for the
same tasks (the benchmark's "before" rows).
"""

from __future__ import annotations

from types import MappingProxyType

__all__ = ["EVAL_EPISODES", "EVAL_FRACTION", "LONG_RUNS", "SOLVED", "SUITE", "eval_freq", "run_steps"]

#: each task's budget of environment steps, at which the benchmark's tables report
SUITE = MappingProxyType(
    {
        "Pendulum-v1": 100_000,
        "InvertedPendulum-v5": 100_000,
        "InvertedDoublePendulum-v5": 300_000,
        "LunarLanderContinuous-v3": 500_000,
        "BipedalWalker-v3": 1_000_000,
        "Hopper-v5": 1_000_000,
        "Walker2d-v5": 1_000_000,
        "HalfCheetah-v5": 1_000_000,
        "Ant-v5": 1_000_000,
    }
)

#: the tasks whose runs go on past the budget, to these many steps (where stream AC(lambda)'s
#: reference figures are, its step count unstated)
LONG_RUNS = MappingProxyType({"Hopper-v5": 3_000_000, "Walker2d-v5": 3_000_000})

#: an evaluation every this fraction of the budget (10 deterministic episodes, as the Zoo's EvalCallback)
EVAL_FRACTION = 0.05
EVAL_EPISODES = 10

#: the return that counts as solved, for the tasks that have one
SOLVED = MappingProxyType(
    {
        "Pendulum-v1": -200.0,
        "InvertedPendulum-v5": 1000.0,
        "InvertedDoublePendulum-v5": 9000.0,
        "LunarLanderContinuous-v3": 200.0,
        "BipedalWalker-v3": 250.0,
    }
)


def run_steps(env: str) -> int:
    """
    The environment steps of a run on a task of the suite: its budget, or more for :data:`LONG_RUNS`.

    :param env: a task of :data:`SUITE`
    """
    if env not in SUITE:
        raise ValueError(f"env must be a task of the suite, one of {list(SUITE)}, got {env!r}")
    return LONG_RUNS.get(env, SUITE[env])


def eval_freq(env: str) -> int:
    """
    The steps between two evaluations on a task of the suite: :data:`EVAL_FRACTION` of its budget.

    :param env: a task of :data:`SUITE`
    """
    run_steps(env)  # refuses a task not of the suite
    return round(SUITE[env] * EVAL_FRACTION)
