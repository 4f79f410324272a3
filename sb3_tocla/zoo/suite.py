"""
The continuous-control suite of docs/benchmark.md: nine standard tasks, each with its budget of
environment steps, its evaluation schedule and, where the field has one, the return that counts as
solved. Our hyper-parameter files (``sb3_tocla/zoo/hyperparams/``) hold one entry per task with the
streaming recipe, the same for every task; ``hyperparams/paper/`` holds the paper's settings for the
same tasks (the benchmark's "before" rows).
"""

from __future__ import annotations

from types import MappingProxyType

__all__ = [
    "EVAL_EPISODES",
    "EVAL_FRACTION",
    "LONG_RUNS",
    "PUBLISHED",
    "RANDOM_SCORES",
    "REFERENCE_SCORES",
    "REFERENCE_TERMS",
    "SOLVED",
    "STREAM_AC_REFERENCE",
    "SUITE",
    "WALL_CLOCK_EVAL_FREQ",
    "WALL_CLOCK_TASKS",
    "eval_freq",
    "run_steps",
]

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

#: the tasks where SB3's algorithms run for the wall time of our runs at the budget, on this machine
#: (``comparison --suite --wall-clock``; their folders ``<output>/<env>/wall-clock/<algo>/``)
WALL_CLOCK_TASKS = ("Hopper-v5", "HalfCheetah-v5")
#: SB3's algorithms of those runs, with the steps between their evaluations (SAC's steps are slow,
#: PPO's fast: some 20 evaluations each in the time of ours)
WALL_CLOCK_EVAL_FREQ = MappingProxyType({"sac": 5_000, "ppo": 25_000})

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


#: the published figures the benchmark is read against: the RL Baselines3 Zoo's ``benchmark.md``
#: (one run each, deterministic evaluation), per task of the suite and algorithm: (mean return, the
#: task version it was measured on, its training steps). No entries for InvertedPendulum and
#: InvertedDoublePendulum there; A2C has none for Walker2d and Ant.
PUBLISHED: MappingProxyType = MappingProxyType(
    {
        "Pendulum-v1": {
            "sac": (-157.0, "Pendulum-v1", 20_000),
            "td3": (-151.9, "Pendulum-v1", 20_000),
            "ppo": (-172.2, "Pendulum-v1", 100_000),
            "a2c": (-163.0, "Pendulum-v1", 1_000_000),
        },
        "LunarLanderContinuous-v3": {
            "sac": (260.4, "LunarLanderContinuous-v2", 500_000),
            "td3": (207.5, "LunarLanderContinuous-v2", 300_000),
            "tqc": (278.0, "LunarLanderContinuous-v2", 500_000),
            "ppo": (270.9, "LunarLanderContinuous-v2", 1_000_000),
            "a2c": (84.2, "LunarLanderContinuous-v2", 5_000_000),
        },
        "BipedalWalker-v3": {
            "sac": (297.7, "BipedalWalker-v3", 500_000),
            "td3": (306.0, "BipedalWalker-v3", 1_000_000),
            "tqc": (329.8, "BipedalWalker-v3", 500_000),
            "ppo": (213.3, "BipedalWalker-v3", 5_000_000),
            "a2c": (299.8, "BipedalWalker-v3", 5_000_000),
        },
        "Hopper-v5": {
            "sac": (2325.5, "Hopper-v3", 1_000_000),
            "td3": (3606.4, "Hopper-v3", 1_000_000),
            "tqc": (3754.2, "Hopper-v3", 1_000_000),
            "ppo": (2410.4, "Hopper-v3", 1_000_000),
            "a2c": (733.5, "Hopper-v3", 1_000_000),
        },
        "Walker2d-v5": {
            "sac": (3863.2, "Walker2d-v3", 1_000_000),
            "td3": (4717.8, "Walker2d-v3", 1_000_000),
            "tqc": (4380.7, "Walker2d-v3", 1_000_000),
            "ppo": (3478.8, "Walker2d-v3", 1_000_000),
        },
        "HalfCheetah-v5": {
            "sac": (9535.5, "HalfCheetah-v3", 1_000_000),
            "td3": (9655.7, "HalfCheetah-v3", 1_000_000),
            "tqc": (12089.9, "HalfCheetah-v3", 1_000_000),
            "ppo": (5819.1, "HalfCheetah-v3", 1_000_000),
            "a2c": (3041.2, "HalfCheetah-v3", 1_000_000),
        },
        "Ant-v5": {
            "sac": (4615.8, "Ant-v3", 1_000_000),
            "td3": (5813.3, "Ant-v3", 1_000_000),
            "tqc": (3339.4, "Ant-v3", 1_000_000),
            "ppo": (1327.2, "Ant-v3", 1_000_000),
        },
    }
)

#: stream AC(lambda)'s reference figures (the figure in its reference code's README; steps and runs not stated)
STREAM_AC_REFERENCE = MappingProxyType({"Hopper-v5": (2173.0, "Hopper-v4"), "Walker2d-v5": (4335.0, "Walker2d-v4")})

#: stream AC(lambda)'s own terms (docs/benchmark.md, "On stream AC(lambda)'s terms"): the tasks of its
#: reference figures, in the version its reference code pins (gymnasium 0.29), and the steps its
#: continuous-control script runs by default; StreamAC's hyper-parameter file has an entry for each
REFERENCE_TERMS = MappingProxyType({"Hopper-v4": 2_000_000, "Walker2d-v4": 2_000_000})

#: the mean return of uniformly random actions over 100 episodes (``benchmarks/random_scores.py``):
#: a normalised score of 0
RANDOM_SCORES = MappingProxyType(
    {
        "Pendulum-v1": -1245.7,
        "InvertedPendulum-v5": 5.0,
        "InvertedDoublePendulum-v5": 47.6,
        "LunarLanderContinuous-v3": -202.2,
        "BipedalWalker-v3": -101.7,
        "Hopper-v5": 18.8,
        "Walker2d-v5": 1.6,
        "HalfCheetah-v5": -288.2,
        "Ant-v5": -50.3,
    }
)

#: a normalised score of 1: the solved return where the suite has one, else SAC's published Zoo figure
REFERENCE_SCORES = MappingProxyType({env: SOLVED[env] if env in SOLVED else PUBLISHED[env]["sac"][0] for env in SUITE})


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
