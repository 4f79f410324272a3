"""
AC, CACLA, FAC, TOCLA and StreamAC against SB3's SAC, TD3, PPO and A2C, each trained by the RL
Baselines3 Zoo with its hyper-parameter file (the Zoo's published ones for SB3's algorithms, ours for
ours), at one budget of environment steps and over the same seeds; ``ac_paper``, ``cacla_paper``,
``fac_paper`` and ``tocla_paper`` are the paper's four with the paper's settings
(``sb3_tocla/zoo/hyperparams/paper/``).

``--suite`` runs the continuous-control suite instead (:mod:`sb3_tocla.zoo.suite`, docs/benchmark.md):
every task with its own budget and evaluation schedule, one comparison folder per task
(``<output>/<env>/``), the runs of every task and seed in one queue, seed by seed; with
``--wall-clock`` SB3's SAC and PPO on the suite's wall-clock tasks for the wall time of our runs
there (``<output>/<env>/wall-clock/<algo>/``, each run stopped at the budget or at those seconds).

``python -m sb3_tocla.zoo.comparison --output results/comparison`` runs every (algorithm, seed)
pair as its own ``python -m sb3_tocla.zoo train`` process, ``--workers`` at a time, then writes the
report: ``comparison.md`` (the table), ``comparison.png`` (the curves) and ``summary.json``.
Finished runs are skipped, so the same command resumes after a stop; ``--report-only`` only
reports. A run is finished when its ``run.json`` exists, which is written (atomically) once its
process has ended with status 0; a run that fails leaves ``<algo>.error.txt`` and the others go on.
Ctrl-C kills every run's process at once (their sessions are their own: the Zoo would save a model
cut short and end with status 0 on a Ctrl-C of its own), records nothing of the runs cut short
(their folders are removed when they run again) and exits with status 130; SIGTERM (``kill``, a
batch scheduler's stop) does the same and exits with status 143. SIGUSR1 (``kill -USR1 <pid>``)
stops the command gently: the runs in progress go on to their end and are recorded, no other starts,
the report is written and the command exits with status 0; the same command run again goes on. (On
a Dask cluster, whose queue cannot tell the runs in progress from those waiting, SIGUSR1 cancels
every run not finished, and those in progress go on on the cluster and are recorded when they end,
as after a Ctrl-C.)

The command line and what only it uses; the rest of the comparison is in modules whose imports point
one way (this module -> the runner and the reports -> the layout): the queue, its locks and its
signals in :mod:`sb3_tocla.zoo.runner`, the report of one comparison in :mod:`sb3_tocla.zoo.report`
and of the suite in :mod:`sb3_tocla.zoo.suite_report`, the layout of the output folder and its
reading in :mod:`sb3_tocla.zoo.layout`.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import numpy as np

from sb3_tocla.tuning.commands import dask_executor, directory, env_id, finite_float, interrupted, positive_int, stop_signals
from sb3_tocla.zoo import ALGORITHMS
from sb3_tocla.zoo import suite as suite_tasks
from sb3_tocla.zoo.curves import wall_time_at
from sb3_tocla.zoo.layout import ALGOS, load_run, load_runs, read_record, read_settings, wall_clock_folder
from sb3_tocla.zoo.report import report
from sb3_tocla.zoo.runner import Job, hyperparams_path, run_all, run_jobs
from sb3_tocla.zoo.suite_report import suite_report

# Job, load_run, report, run_all and run_jobs: the Python API this module documented before the comparison was
# split by responsibility, kept importable from here (docs/api/zoo.rst documents each in its own module)
__all__ = ["Job", "build_parser", "load_run", "main", "our_wall_time", "report", "run_all", "run_jobs"]


def _has_hyperparams(algo: str, env: str) -> bool:
    # as the Zoo's train looks them up: the env's own entry, the Atari entry for an Atari env, or a default
    import gymnasium as gym
    import yaml

    entries = yaml.safe_load(hyperparams_path(algo, env).read_text()) or {}
    atari = "atari" in entries and "AtariEnv" in str(gym.spec(env).entry_point)
    return env in entries or "default" in entries or atari


def _hyperparameter(text: str) -> str:
    # one of the Zoo's --hyperparams entries, NAME:VALUE
    name, colon, value = text.partition(":")
    if not colon or not name.isidentifier() or not value:
        raise argparse.ArgumentTypeError(f"must be NAME:VALUE (as the Zoo's --hyperparams), got {text!r}")
    return text


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of :func:`main`."""
    parser = argparse.ArgumentParser(
        prog="python -m sb3_tocla.zoo.comparison",
        description="Our algorithms against SB3's, each trained by the RL Baselines3 Zoo at one budget of steps.",
        epilog="Ctrl-C stops every run at once (exit status 130; SIGTERM too, 143): the runs that finished are kept, those "
        "cut short are not, and the same command trains them again. SIGUSR1 (kill -USR1 PID) lets the runs in progress "
        "finish and starts no more.",
    )
    parser.add_argument("--output", type=directory, required=True, help="the comparison's folder (resumed if it exists)")
    parser.add_argument(
        "--algos",
        nargs="+",
        choices=ALGOS,
        help="the algorithms (Zoo names; default: all, with --suite ours with the recipe, "
        f"with --wall-clock {' '.join(suite_tasks.WALL_CLOCK_EVAL_FREQ)})",
    )
    parser.add_argument("--seeds", type=positive_int, default=10, help="seeds 0 .. N-1")
    parser.add_argument("--env", type=env_id, help="gymnasium environment id (default: MountainCarContinuous-v0)")
    parser.add_argument("--steps", type=positive_int, help="environment steps of every run (default: 50000)")
    parser.add_argument("--eval-freq", type=positive_int, help="steps between evaluations, <= --steps (default: 10000)")
    parser.add_argument("--eval-episodes", type=positive_int, help="episodes of each evaluation (default: 5)")
    parser.add_argument(
        "--suite",
        action="store_true",
        help="the continuous-control suite (docs/benchmark.md): every task with its own budget and evaluations, "
        "one folder per task in --output; not with --env, --steps, --eval-freq, --eval-episodes, --budgets, --solved-return",
    )
    parser.add_argument(
        "--envs", nargs="+", choices=list(suite_tasks.SUITE), metavar="ENV", help="with --suite: these of its tasks only"
    )
    parser.add_argument(
        "--no-long-runs",
        action="store_true",
        help="with --suite: every run ends at its task's budget ("
        + ", ".join(f"{env} not to {steps:,}" for env, steps in suite_tasks.LONG_RUNS.items())
        + ")",
    )
    parser.add_argument(
        "--wall-clock",
        action="store_true",
        help="with --suite: SB3's algorithms on "
        f"{' and '.join(suite_tasks.WALL_CLOCK_TASKS)} (those of --envs) for the wall time of our finished runs "
        "at the budget, in <output>/<env>/wall-clock/<algo>/ (the report's return-against-seconds curves)",
    )
    parser.add_argument(
        "--hyperparams",
        nargs="+",
        type=_hyperparameter,
        metavar="NAME:VALUE",
        help="override these entries of every run's hyper-parameters, as the Zoo's --hyperparams "
        "(e.g. bootstrap_time_limits:True env_wrapper:None); part of the comparison's settings",
    )
    parser.add_argument("--workers", type=positive_int, default=1, help="runs at a time (one process each)")
    parser.add_argument(
        "--dask-scheduler",
        metavar="ADDRESS",
        help="run on this Dask cluster instead of --workers (--output on a file system its workers share)",
    )
    parser.add_argument(
        "--budgets", type=positive_int, nargs="+", help="the table's step budgets, <= --steps (default: 20000 and --steps)"
    )
    parser.add_argument(
        "--solved-return", type=finite_float, help="the return that counts as solved (default: the env's threshold)"
    )
    parser.add_argument("--report-only", action="store_true", help="only write the report from the finished runs")
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    """
    The command line: ``python -m sb3_tocla.zoo.comparison --output DIR [options]``.

    :param argv: the arguments (default: ``sys.argv[1:]``)
    :raises SystemExit: 130 on Ctrl-C; with a message when runs failed or there is nothing to report
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    args.drain = threading.Event()  # SIGUSR1: the runs in progress finish, no more start
    go_on = "run the same command again to go on"
    try:
        with stop_signals(args.drain):
            _compare(parser, args)
    except KeyboardInterrupt as error:  # Ctrl-C, or SIGTERM (Terminated)
        raise SystemExit(interrupted(parser.prog, f"the finished runs are kept in {args.output}; {go_on}", error)) from None
    if args.drain.is_set():
        if args.dask_scheduler:
            kept = "the runs in progress on the cluster go on there and are recorded when they end: let them end, then"
        else:
            kept = "the runs that finished are kept;"
        print(f"{parser.prog}: SIGUSR1: no run started after it; {kept} {go_on}", file=sys.stderr)


_DEFAULTS = {"env": "MountainCarContinuous-v0", "steps": 50_000, "eval_freq": 10_000, "eval_episodes": 5}


def _compare(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    import gymnasium as gym

    twice = sorted({a for a in args.algos or () if args.algos.count(a) > 1})
    if twice:
        parser.error(f"argument --algos: each algorithm once, got {', '.join(twice)} more than once")
    for name in ("wall_clock", "no_long_runs"):
        if getattr(args, name) and not args.suite:
            parser.error(f"argument --{name.replace('_', '-')}: only with --suite")
    if args.suite:
        _compare_suite(parser, args)
        return
    if args.envs:
        parser.error("argument --envs: only with --suite (give one task with --env)")
    args.algos = args.algos or list(ALGOS)
    for name, value in _DEFAULTS.items():
        if getattr(args, name) is None:
            setattr(args, name, value)
    settings = {"env": args.env, "steps": args.steps, "eval_freq": args.eval_freq, "eval_episodes": args.eval_episodes}
    if args.hyperparams:
        settings["hyperparams"] = list(args.hyperparams)
    if args.report_only:
        settings = read_settings(args.output)
        if settings is None:
            raise SystemExit(f"no comparison in {args.output}: run it first (without --report-only)")
    if args.solved_return is None and gym.spec(settings["env"]).reward_threshold is None:
        parser.error(f"argument --solved-return: is needed, since {settings['env']} has no reward_threshold")
    too_big = [b for b in args.budgets or () if b > settings["steps"]]
    if too_big:
        parser.error(f"argument --budgets: each must be <= the steps of every run ({settings['steps']}), got {too_big}")
    failed = 0
    if not args.report_only:
        if args.eval_freq > args.steps:
            parser.error(f"argument --eval-freq: must be <= --steps ({args.steps}), got {args.eval_freq}")
        missing = [a for a in args.algos if not _has_hyperparams(a, args.env)]
        if missing:
            parser.error(
                f"argument --env: no hyper-parameters for {args.env} of {', '.join(missing)} "
                f"(in {', '.join(str(hyperparams_path(a, args.env)) for a in missing)})"
            )
        failed = _on_executor(
            parser,
            args,
            lambda executor: run_all(
                args.output,
                args.algos,
                range(args.seeds),
                settings,
                workers=args.workers,
                executor=executor,
                drain=args.drain,
            ),
        )
    report(args.output, args.budgets, args.solved_return)
    print(f"wrote {args.output / 'comparison.md'}, comparison.png and summary.json")
    if failed:
        raise SystemExit(f"{failed} runs failed: see the <algo>.error.txt files in {args.output / 'runs'}")


def _on_executor(parser: argparse.ArgumentParser, args: argparse.Namespace, work: Callable[[Executor | None], int]) -> int:
    # the runs on the Dask cluster of --dask-scheduler (its client closed after them), or on local processes (None)
    executor, client = dask_executor(args.dask_scheduler, parser)
    try:
        return work(executor)
    finally:
        if client is not None:
            client.close()


def _run_queue(parser: argparse.ArgumentParser, args: argparse.Namespace, jobs: Sequence[Job]) -> int:
    # the jobs, --workers at a time or on the cluster of --dask-scheduler, until done or drained (SIGUSR1)
    workers, drain = args.workers, args.drain
    return _on_executor(parser, args, lambda executor: run_jobs(jobs, workers=workers, executor=executor, drain=drain))


def _suite_settings(env: str, budget_only: bool = False) -> dict[str, Any]:
    # the comparison settings of a task of the suite: to its long run's steps, or with budget_only to its budget
    return {
        "env": env,
        "steps": suite_tasks.SUITE[env] if budget_only else suite_tasks.run_steps(env),
        "eval_freq": suite_tasks.eval_freq(env),
        "eval_episodes": suite_tasks.EVAL_EPISODES,
    }


def _solved_return(env: str) -> float:
    # the suite's solved return, else the env's threshold, else none (NaN)
    import gymnasium as gym

    threshold = suite_tasks.SOLVED.get(env, gym.spec(env).reward_threshold)
    return math.nan if threshold is None else float(threshold)


def _compare_suite(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    # every task of the suite (or of --envs), the runs of all of them in one queue, seed by seed
    given = [f"--{name.replace('_', '-')}" for name in (*_DEFAULTS, "budgets", "solved_return") if getattr(args, name)]
    if given:
        parser.error(f"argument --suite: not with {', '.join(given)}: the suite sets them for each task")
    envs = args.envs or list(suite_tasks.SUITE)
    if args.report_only and not any(
        (args.output / env / "comparison.json").exists() or any((args.output / env / "wall-clock").glob("*/comparison.json"))
        for env in envs
    ):
        raise SystemExit(f"no comparison in {args.output}: run it first (without --report-only)")
    if args.wall_clock:
        if args.no_long_runs:
            parser.error("argument --no-long-runs: not with --wall-clock (whose runs end at the budget or the seconds)")
        _compare_wall_clock(parser, args, envs)
        return
    args.algos = args.algos or list(ALGORITHMS)
    if not args.report_only:
        missing = [f"{env} of {a}" for env in envs for a in args.algos if not _has_hyperparams(a, env)]
        if missing:
            parser.error(f"argument --algos: no hyper-parameters for {', '.join(missing)}")
        overrides = {"hyperparams": list(args.hyperparams)} if args.hyperparams else {}
        jobs = [
            Job(args.output / env, {**_suite_settings(env, args.no_long_runs), **overrides}, algo, seed)
            for seed in range(args.seeds)
            for env in envs
            for algo in args.algos
        ]
        failed = _run_queue(parser, args, jobs)
    else:
        failed = 0
    for env in envs:
        folder = args.output / env
        settings = read_settings(folder)
        if settings is None or not any(_readable(path) for path in folder.glob("runs/seed_*/**/run.json")):
            continue
        budget, steps = suite_tasks.SUITE[env], settings["steps"]
        budgets = sorted({budget // 10, budget // 2, budget, steps})
        report(folder, budgets, _solved_return(env))
        print(f"wrote {folder / 'comparison.md'}, comparison.png and summary.json")
    _suite_report(args.output, args.report_only)
    if failed:
        raise SystemExit(f"{failed} runs failed: see the <algo>.error.txt files in {args.output}/<env>/runs")


def _readable(path: Path) -> bool:
    # whether a run's record can be read (no warning: the report names those it cannot)
    try:
        read_record(path)
    except ValueError:
        return False
    return True


def _suite_report(output: Path, required: bool = False) -> None:
    # the suite's report, if a run has finished; with required (--report-only), a refusal if none has
    if any(output.glob("*/runs/seed_*/**/run.json")):
        suite_report(output)
        print(f"wrote {output / 'benchmark.md'}, headline.md, curves.png, wall_clock.png, aggregates.png and summary.json")
    elif required:
        raise SystemExit(f"no finished run in {output}: run the suite first (without --report-only)")


def our_wall_time(folder: Path, env: str, steps: int) -> float:
    """
    The wall time SB3's algorithms get on a task: of our algorithms with the recipe that have finished
    runs there, the longest median over seeds of the wall-clock seconds at ``steps`` (from their
    Monitor files, evaluations included, as the report's curves against seconds).

    :param folder: the task's comparison folder in the suite
    :param env: the task
    :param steps: the steps (the task's budget)
    :return: the seconds, rounded up
    :raises SystemExit: when none of ours has finished a run there
    """
    medians = []
    for algo in ALGORITHMS:
        seconds = [float(wall_time_at(np.array([steps]), r["monitor_steps"], r["monitor_times"])[0])
                   for r in load_runs(folder, env, algo)]  # fmt: skip
        if seconds:
            medians.append(float(np.median(seconds)))
    if not medians:
        raise SystemExit(f"no finished run of ours on {env} in {folder}: run the suite there first (without --wall-clock)")
    if max(medians) <= 0:
        raise SystemExit(f"the finished runs of ours on {env} in {folder} record no wall time (empty Monitor files)")
    return float(math.ceil(max(medians)))


def _compare_wall_clock(parser: argparse.ArgumentParser, args: argparse.Namespace, envs: Sequence[str]) -> None:
    # SB3's algorithms on the wall-clock tasks for the wall time of ours: one comparison folder per (task, algorithm)
    algos = args.algos or list(suite_tasks.WALL_CLOCK_EVAL_FREQ)
    wrong = [a for a in algos if a not in suite_tasks.WALL_CLOCK_EVAL_FREQ]
    if wrong:
        parser.error(
            f"argument --algos: with --wall-clock, SB3's algorithms of the wall-clock runs "
            f"({', '.join(suite_tasks.WALL_CLOCK_EVAL_FREQ)}), got {', '.join(wrong)}"
        )
    if any(h.startswith("callback:") for h in args.hyperparams or ()):
        parser.error("argument --hyperparams: not callback with --wall-clock (its runs' callback stops them in time)")
    tasks = [env for env in envs if env in suite_tasks.WALL_CLOCK_TASKS]
    if not tasks:
        parser.error(f"argument --envs: --wall-clock runs on {', '.join(suite_tasks.WALL_CLOCK_TASKS)}, none given")
    failed = 0
    if not args.report_only:
        missing = [f"{env} of {a}" for env in tasks for a in algos if not _has_hyperparams(a, env)]
        if missing:
            parser.error(f"argument --algos: no hyper-parameters for {', '.join(missing)}")
        jobs = []
        for env in tasks:
            # the wall time recorded when the task's first wall-clock runs began (kept on resume, and the same for
            # every algorithm of the task), else the wall time of ours now
            recorded = [
                settings["seconds"]
                for a in suite_tasks.WALL_CLOCK_EVAL_FREQ
                if (settings := read_settings(wall_clock_folder(args.output, env, a))) is not None
            ]
            seconds = recorded[0] if recorded else our_wall_time(args.output / env, env, suite_tasks.SUITE[env])
            print(f"{env}: {seconds:g} s a run" + (" (recorded)" if recorded else ""))
            for algo in algos:
                settings = {
                    **_suite_settings(env),
                    "steps": suite_tasks.SUITE[env],
                    "eval_freq": suite_tasks.WALL_CLOCK_EVAL_FREQ[algo],
                    "hyperparams": list(args.hyperparams or ()),
                    "seconds": seconds,
                }
                jobs += [Job(wall_clock_folder(args.output, env, algo), settings, algo, seed) for seed in range(args.seeds)]
        # seed by seed, as the suite
        jobs.sort(key=lambda job: job.seed)
        failed = _run_queue(parser, args, jobs)
    _suite_report(args.output, args.report_only)
    if failed:
        raise SystemExit(f"{failed} runs failed: see the <algo>.error.txt files in {args.output}/<env>/wall-clock")


if __name__ == "__main__":
    main()
