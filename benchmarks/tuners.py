"""Which tuner? GEGA against Optuna's samplers and pruners on the same fitness at an equal budget of steps.

Every study tunes the same fitness (``sb3_tocla.tuning.SB3Fitness``: the area between the best
return and the mean learning curve of whole runs, Equ. 16) over the same search space, with the
run seeds of evaluation i, repeat r given by ``gega.fitness.run_seed(study_seed, i, r)`` in every
arm, until it has used its budget of **environment steps** (the cost a user pays: a pruned arm
evaluates more genomes for the same steps). A study checks the budget before every learning run,
so it overshoots it by at most one run. A run that raises (a constructor refusing a genome, a
divergence) fails its genome in every arm, as ``gega.run`` does: the worst fitness for GEGA, a
``FAIL`` trial for Optuna; the study goes on, and its record lists each failure with its error
(the steps the run took before it raised are not known, so not counted). The arms:

- ``gega``: the paper's GEGA with exact shared-bound pruning (a child's runs stop once they prove
  it cannot be accepted; the runs of a genome, one after the other here, bound it together);
- ``gega-unpruned``: the same GA, every run to its end;
- ``tpe``, ``cmaes``, ``random``: Optuna's samplers (``TPESampler``, ``CmaEsSampler``,
  ``RandomSampler``, seeded with the study seed), every run to its end;
- ``tpe-median``: TPE with Optuna's ``MedianPruner``, told the fitness's lower bound from the
  episodes so far after every episode (step = the episodes run so far over the genome's runs).

The best genome of each study (the best exact fitness it found) is then re-evaluated on 10 run
seeds no study used (``--held-out``), so that a study that got lucky on its own seeds is not
rewarded. One process per study, one torch thread, studies in a queue (``--workers`` at a time);
each study's record is written when it ends (``<output>/<problem>/<arm>/seed_<s>.json``), and a
finished study is skipped on a rerun. A study cut short starts again.

    python benchmarks/tuners.py --problem mountain-car-tocla --output results/tuners --seeds 5 --workers 2
    python benchmarks/tuners.py --problem mountain-car-cacla --output results/tuners --seeds 5 --workers 2
    python benchmarks/tuners.py --problem double-pendulum --output results/tuners --seeds 5 --workers 2
    python benchmarks/tuners.py --report results/tuners        # docs/tuning.md's tables and figures

Optuna is a dependency of this benchmark only (``optuna``, and ``cmaes`` for CMA-ES), not of
``gega``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ARMS = ("gega", "gega-unpruned", "tpe", "cmaes", "random", "tpe-median")
#: the held-out run seeds: far from run_seed's 32-bit hashes only by chance, so checked against the studies' own
HELD_OUT_SEEDS = tuple(range(2_000_000_001, 2_000_000_011))


@dataclass(frozen=True)
class Problem:
    """A tuning problem: the fitness's algorithm, env and settings, its genes, and each study's budget of env steps."""

    name: str
    algo: str
    env_id: str
    genes: tuple[tuple[str, float, float, str], ...]  # (name, low, high, "log" or "linear")
    episodes: int
    repeats: int
    best: float
    budget: int
    fixed_kwargs: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    population: int = 8
    tournament: int = 4


def _paper_genes(algo: str) -> tuple[tuple[str, float, float, str], ...]:
    from sb3_tocla import registry

    return tuple((g.name, g.low, g.high, g.mutation) for g in registry.ALGORITHMS[algo].search_space)


def problems() -> dict[str, Problem]:
    """The two problems of the comparison (docs/tuning.md says why these budgets)."""
    out = {}
    for algo in ("TOCLA", "CACLA"):
        # the paper's: its settings and search space, the quick preset's 2 runs x 15 episodes
        out[f"mountain-car-{algo.lower()}"] = Problem(
            f"mountain-car-{algo.lower()}", algo, "MountainCarContinuous-v0", _paper_genes(algo), 15, 2, 100.0, 600_000
        )
    # the streaming recipe on a task of the suite where the settings matter and a run is short; B = 10 a step x 1,000
    out["double-pendulum"] = Problem(
        "double-pendulum",
        "TOCLA",
        "InvertedDoublePendulum-v5",
        (
            ("actor_learning_rate", 0.05, 5.0, "log"),
            ("critic_learning_rate", 0.05, 5.0, "log"),
            ("td_lambda", 0.0, 1.0, "linear"),
            # from the recipe's floor (exploration_std_min 0.1: a start below it is refused by the constructor)
            ("exploration_std", 0.1, 2.0, "log"),
        ),
        600,
        2,
        10_000.0,
        600_000,
        fixed_kwargs={"recipe": "streaming"},
    )
    return out


def smoke_problem(name: str = "smoke") -> Problem:
    """
    A problem of seconds, for the tests: CACLA on MountainCarContinuous-v0, episodes cut at 50 steps,
    too few to reach the goal, so that every return is the actions' cost, <= 0: B = 0 (a bound that
    prunes, where B = 100 would not before the last episode).
    """
    return Problem(
        name,
        "CACLA",
        "MountainCarContinuous-v0",
        _paper_genes("CACLA"),
        2,
        2,
        0.0,
        800,
        fixed_kwargs={"policy_kwargs": {"net_arch": [8, 8]}},
        env_kwargs={"max_episode_steps": 50},
        population=3,
        tournament=2,
    )


# ---- one study -----------------------------------------------------------------------------------


class _Budget(Exception):
    """The study's budget of steps is used: no run starts."""


class _Ledger:
    """What a study has spent and found: the steps of every run, and the best exact fitness after each genome."""

    def __init__(self, budget: int) -> None:
        self.budget = budget
        self.steps = 0
        self.runs = 0
        self.genomes = 0
        self.seeds: list[int] = []
        self.trajectory: list[tuple[int, float]] = []  # (steps so far, best exact fitness so far)
        self.best: tuple[float, dict[str, float]] | None = None
        self.failures: list[dict[str, Any]] = []  # the genomes whose runs raised, with the error

    def before_run(self) -> None:
        if self.steps >= self.budget:
            raise _Budget

    def ran(self, result: dict[str, Any], seed: int) -> None:
        self.steps += int(result["steps"])
        self.runs += 1
        self.seeds.append(seed)

    def evaluated(self, genome: dict[str, float], fitness: float | None) -> None:
        """A genome's evaluation ended: its exact fitness, or None (pruned, or cut by the budget)."""
        self.genomes += 1
        if fitness is not None and math.isfinite(fitness) and (self.best is None or fitness < self.best[0]):
            self.best = (fitness, dict(genome))
        self.trajectory.append((self.steps, math.inf if self.best is None else self.best[0]))

    def failed(self, genome: dict[str, float], seed: int, error: Exception) -> None:
        """A run of the genome raised: the genome's evaluation failed (its steps are not known)."""
        self.runs += 1
        self.seeds.append(seed)
        self.failures.append({"genome": dict(genome), "seed": seed, "error": f"{type(error).__name__}: {error}"})
        self.evaluated(genome, None)


class _EarlierRuns:
    """The peers of a run when a genome's runs go one after the other: the runs of it that have ended."""

    def __init__(self, results: list[dict[str, Any]]) -> None:
        self._results = results

    def publish(self, partial: Any) -> None:
        pass

    def others(self) -> list[Any]:
        return list(self._results)


def _fitness(problem: Problem):
    from sb3_tocla.tuning import SB3Fitness

    return SB3Fitness(
        problem.algo, problem.env_id, problem.fixed_kwargs, problem.episodes, problem.repeats, problem.best, problem.env_kwargs
    )


def _gega_study(problem: Problem, seed: int, ledger: _Ledger, prune: bool) -> None:
    import gega
    from gega.fitness import run_seed

    fitness = _fitness(problem)
    genes = [gega.Gene(name, low, high, mutation, 0.5, 1e-6) for name, low, high, mutation in problem.genes]
    ga = gega.GEGA(genes, problem.population, 10**9, True, problem.tournament, seed=seed)
    while not ga.done:
        for candidate in ga.ask():
            genome = ga.genome(candidate)
            stop_at = None
            if prune:
                stop_at = ga.worst_fitness if candidate.pruned or candidate.stop_at is None else candidate.stop_at
            results: list[Any] = []
            failed = False
            for repeat in range(problem.repeats):
                ledger.before_run()
                run_seed_ = run_seed(seed, candidate.index, repeat)
                earlier = [r.result if isinstance(r, gega.Pruned) else r for r in results]
                try:
                    result = fitness.run(genome, run_seed_, stop_at, _EarlierRuns(earlier))
                except gega.PruningError:
                    raise  # B is not a bound of the returns: the problem is wrong, not the genome
                except Exception as error:
                    ledger.failed(genome, run_seed_, error)
                    failed = True
                    break
                ledger.ran(result.result if isinstance(result, gega.Pruned) else result, run_seed_)
                results.append(result)
                if isinstance(result, gega.Pruned):
                    break  # its bound alone settles the genome (the runs not started count 0 in it): exact
            if failed:
                ga.tell(candidate.index, math.inf)  # a failed evaluation: the worst fitness
                continue
            value = fitness.combine(results)
            pruned = any(isinstance(r, gega.Pruned) for r in results)
            ledger.evaluated(genome, None if pruned else value)
            ga.tell(candidate.index, value, pruned=pruned)


def _optuna_study(problem: Problem, seed: int, ledger: _Ledger, arm: str) -> None:
    import optuna

    from gega.fitness import run_seed
    from sb3_tocla.tuning import area_lower_bound

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    samplers: dict[str, Callable[[], Any]] = {
        "tpe": lambda: optuna.samplers.TPESampler(seed=seed),
        "tpe-median": lambda: optuna.samplers.TPESampler(seed=seed),
        "random": lambda: optuna.samplers.RandomSampler(seed=seed),
        "cmaes": lambda: optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False),
    }
    pruner = optuna.pruners.MedianPruner(n_startup_trials=5) if arm == "tpe-median" else optuna.pruners.NopPruner()
    study = optuna.create_study(direction="minimize", sampler=samplers[arm](), pruner=pruner)
    fitness = _fitness(problem)
    while True:
        trial = study.ask()
        genome = {
            name: trial.suggest_float(name, low, high, log=mutation == "log") for name, low, high, mutation in problem.genes
        }
        finished: list[list[float]] = []
        state = {"step": 0, "pruned": False}

        def report(returns: list[float], finished=finished, state=state, trial=trial) -> bool:
            # the fitness's lower bound from the episodes so far, at the number of episodes so far
            state["step"] += 1
            trial.report(
                area_lower_bound([*finished, returns], problem.repeats, problem.episodes, problem.best), state["step"]
            )
            state["pruned"] = trial.should_prune()
            return state["pruned"]

        results = []
        failed = False
        try:
            for repeat in range(problem.repeats):
                ledger.before_run()
                run_seed_ = run_seed(seed, trial.number, repeat)
                try:
                    result = _run(fitness, genome, run_seed_, report if arm == "tpe-median" else None)
                except Exception as error:
                    ledger.failed(genome, run_seed_, error)
                    failed = True
                    break
                ledger.ran(result, run_seed_)
                if state["pruned"]:
                    break
                state["step"] += 1  # the run's last episode, which stop_early is not called for
                finished.append(result["returns"])
                results.append(result)
        except _Budget:
            study.tell(trial, state=optuna.trial.TrialState.FAIL)  # cut by the budget: not a genome evaluated
            raise
        if failed:
            study.tell(trial, state=optuna.trial.TrialState.FAIL)  # a failed evaluation
            continue
        if state["pruned"]:
            study.tell(trial, state=optuna.trial.TrialState.PRUNED)
            ledger.evaluated(genome, None)
            continue
        value = fitness.combine(results)
        study.tell(trial, value)
        ledger.evaluated(genome, value)


def _run(
    fitness: Any, genome: dict[str, float], seed: int, stop_early: Callable[[list[float]], bool] | None
) -> dict[str, Any]:
    """One learning run of the fitness, with Optuna's pruner deciding after every episode (``stop_early``)."""
    from sb3_tocla.tuning.episodes import train_for_episodes

    run = train_for_episodes(
        fitness.algorithm_class,
        fitness.env_id,
        fitness._kwargs(genome),
        seed,
        fitness.episodes,
        fitness.env_kwargs,
        stop_early,
    )
    return {"returns": run.returns, "steps": run.steps}


def held_out(problem: Problem, genome: dict[str, float], seeds: tuple[int, ...] = HELD_OUT_SEEDS) -> dict[str, Any]:
    """The fitness of ``genome`` over runs of ``seeds`` (Equ. 16 with n = len(seeds)), the runs' steps and their wall time."""
    from sb3_tocla.tuning import area_to_best

    fitness = _fitness(problem)
    start = time.perf_counter()
    runs = [_run(fitness, genome, seed, None) for seed in seeds]
    return {
        "fitness": area_to_best([r["returns"] for r in runs], problem.best),
        "mean_return": float(np.mean([np.mean(r["returns"]) for r in runs])),
        "steps": int(sum(r["steps"] for r in runs)),
        "wall_s": time.perf_counter() - start,
    }


def default_genome(problem: Problem) -> dict[str, float]:
    """The values the algorithm takes for the problem's genes when none is given (its settings' defaults)."""
    from sb3_tocla import registry

    model = registry.ALGORITHMS[problem.algo].algorithm_class(
        "MlpPolicy", problem.env_id, **problem.fixed_kwargs, device="cpu"
    )
    return {name: float(getattr(model, name)) for name, *_ in problem.genes}


def untuned(problem: Problem, output: Path) -> dict[str, Any]:
    """
    The held-out fitness of :func:`default_genome`, the score to beat, written once to
    ``<output>/<problem>/defaults.json`` (read back on a rerun).
    """
    path = output / problem.name / "defaults.json"
    if path.exists():
        return json.loads(path.read_text())
    genome = default_genome(problem)  # (each run sets one torch thread itself)
    record = {"problem": problem.name, "genome": genome, "held_out": held_out(problem, genome)}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=1))
    return record


def study(problem: Problem, arm: str, seed: int, held_out_seeds: tuple[int, ...] = HELD_OUT_SEEDS) -> dict[str, Any]:
    """
    One study of ``arm`` on ``problem`` to its budget, then its best genome on the held-out seeds.

    :return: the study's record (see the module's docstring)
    """
    import torch

    if arm not in ARMS:
        raise ValueError(f"arm must be one of {ARMS}, got {arm!r}")
    torch.set_num_threads(1)
    ledger = _Ledger(problem.budget)
    start = time.perf_counter()
    try:
        if arm.startswith("gega"):
            _gega_study(problem, seed, ledger, prune=arm == "gega")
        else:
            _optuna_study(problem, seed, ledger, arm)
    except _Budget:
        pass
    wall = time.perf_counter() - start
    shared = set(ledger.seeds) & set(held_out_seeds)
    if shared:
        raise RuntimeError(f"held-out seeds {sorted(shared)} were used by the study")
    record: dict[str, Any] = {
        "problem": problem.name,
        "arm": arm,
        "seed": seed,
        "budget": problem.budget,
        "steps": ledger.steps,
        "runs": ledger.runs,
        "genomes": ledger.genomes,
        "wall_s": wall,
        "trajectory": ledger.trajectory,
        "best_fitness": None if ledger.best is None else ledger.best[0],
        "best_genome": None if ledger.best is None else ledger.best[1],
        "failures": ledger.failures,
    }
    if ledger.best is not None:
        record["held_out"] = held_out(problem, ledger.best[1], held_out_seeds)
    return record


def _record_path(output: Path, problem: str, arm: str, seed: int) -> Path:
    return output / problem / arm / f"seed_{seed}.json"


def _study_job(problem: Problem, arm: str, seed: int, output: str) -> str:
    record = study(problem, arm, seed)
    path = _record_path(Path(output), problem.name, arm, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_suffix(".json.tmp")
    temporary.write_text(json.dumps(record, indent=1))
    os.replace(temporary, path)
    return str(path)


def run_studies(problem: Problem, arms: tuple[str, ...], seeds: range, output: Path, workers: int = 1) -> list[Path]:
    """
    Every (arm, seed) study not yet recorded, seed by seed, ``workers`` at a time (one process each),
    then :func:`untuned` (the algorithm's own settings on the held-out seeds) if not yet recorded.
    A study that raises is reported and not recorded, the others go on; then SystemExit names it.
    """
    todo = []
    for s in seeds:
        for arm in arms:
            path = _record_path(output, problem.name, arm, s)
            if not path.exists():
                todo.append((arm, s))
            elif json.loads(path.read_text())["budget"] != problem.budget:
                raise SystemExit(f"{path} is a study of another budget than {problem.budget:,}: choose another --output")
    done = []
    broken = []
    with ProcessPoolExecutor(max(1, workers)) as pool:
        futures = {pool.submit(_study_job, problem, arm, s, str(output)): (arm, s) for arm, s in todo}
        for future in as_completed(futures):
            arm, s = futures[future]
            try:
                path = Path(future.result())
            except Exception as error:  # the other studies go on; this one is not recorded, and runs again
                print(f"{problem.name} {arm} seed {s}: failed, not recorded: {type(error).__name__}: {error}", flush=True)
                broken.append(f"{arm} seed {s}")
                continue
            record = json.loads(path.read_text())
            held = record.get("held_out", {}).get("fitness")
            print(
                f"{problem.name} {arm} seed {s}: {record['genomes']} genomes, {record['steps']:,} steps, "
                f"{record['wall_s']:.0f} s, best {record['best_fitness']}, held-out {held}",
                flush=True,
            )
            done.append(path)
    untuned(problem, output)
    if broken:
        raise SystemExit(f"{len(broken)} studies of {problem.name} failed ({', '.join(broken)}); the others are recorded")
    return done


# ---- the report --------------------------------------------------------------------------------------


def _interval(values: np.ndarray, reps: int = 5000, seed: int = 0) -> tuple[float, float, float]:
    """The mean and its 95% percentile-bootstrap interval (over study seeds)."""
    rng = np.random.default_rng(seed)
    means = rng.choice(values, size=(reps, len(values)), replace=True).mean(axis=1)
    return float(values.mean()), float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def load_records(folder: Path) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """problem -> arm -> the records of its finished studies, by seed."""
    out: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for path in sorted(folder.glob("*/*/seed_*.json"), key=lambda p: (p.parts[-3], p.parts[-2], int(p.stem.split("_")[1]))):
        record = json.loads(path.read_text())
        out.setdefault(record["problem"], {}).setdefault(record["arm"], []).append(record)
    return out


def report(folder: Path) -> str:
    """The tables of docs/tuning.md and the figures, written into ``folder``; returns the tables' markdown."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = []
    for name, arms in load_records(folder).items():
        lines += [
            f"### {name}",
            "",
            "| arm | studies | held-out fitness (mean, 95% CI) | held-out mean return | study's best fitness "
            "| genomes | steps | wall (s) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        figure, axis = plt.subplots(figsize=(7, 4))
        for arm in ARMS:
            records = [r for r in arms.get(arm, []) if "held_out" in r]
            if not records:
                continue
            held = np.array([r["held_out"]["fitness"] for r in records])
            mean, low, high = _interval(held)
            lines.append(
                f"| {arm} | {len(records)} | {mean:,.0f} [{low:,.0f}, {high:,.0f}] "
                f"| {np.mean([r['held_out']['mean_return'] for r in records]):,.1f} "
                f"| {np.mean([r['best_fitness'] for r in records]):,.0f} | {np.mean([r['genomes'] for r in records]):.1f} "
                f"| {np.mean([r['steps'] for r in records]):,.0f} | {np.mean([r['wall_s'] for r in records]):,.0f} |"
            )
            grid = np.linspace(0, records[0]["budget"], 101)
            curves = []
            for r in records:
                steps = np.array([s for s, _ in r["trajectory"]])
                best = np.array([b for _, b in r["trajectory"]])
                idx = np.searchsorted(steps, grid, side="right") - 1
                curves.append(np.where(idx >= 0, best[np.maximum(idx, 0)], np.nan))
            curves_array = np.array(curves, dtype=float)
            curves_array[~np.isfinite(curves_array)] = np.nan  # before a study's first exact fitness
            # drawn from the step at which every study of the arm has a best (a median of the studies that
            # have one would rise as the slower ones join)
            median = np.median(curves_array, axis=0)
            quartiles = np.percentile(curves_array, [25, 75], axis=0)
            axis.plot(grid, median, label=arm)
            axis.fill_between(grid, quartiles[0], quartiles[1], alpha=0.15)
        defaults = folder / name / "defaults.json"
        if defaults.exists():
            record = json.loads(defaults.read_text())
            lines.append(
                f"| untuned (the algorithm's defaults) | - | {record['held_out']['fitness']:,.0f} "
                f"| {record['held_out']['mean_return']:,.1f} | - | - | - | - |"
            )
        failed = {arm: sum(len(r.get("failures", [])) for r in arms.get(arm, [])) for arm in ARMS}
        if any(failed.values()):
            counts = ", ".join(f"{arm} {n}" for arm, n in failed.items() if n)
            lines += ["", f"Genomes whose runs raised (the worst fitness; the steps before the error not counted): {counts}."]
        axis.set_xlabel("environment steps")
        axis.set_ylabel("best fitness so far (lower is better)")
        axis.set_title(f"{name}: median and interquartile range over study seeds", fontsize=10)
        axis.legend()
        figure.tight_layout()
        figure.savefig(folder / f"{name}.png", dpi=100)
        plt.close(figure)
        lines += ["", f"![{name}](../{folder.as_posix()}/{name}.png)", ""]
    text = "\n".join(lines) + "\n"
    (folder / "tuners.md").write_text(text)
    return text


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--problem", choices=[*problems(), "smoke"], help="the tuning problem")
    parser.add_argument("--arms", nargs="+", default=list(ARMS), choices=ARMS)
    parser.add_argument("--seeds", type=int, default=5, help="study seeds 0 .. N-1")
    parser.add_argument("--output", type=Path, default=Path("results/tuners"))
    parser.add_argument("--workers", type=int, default=1, help="studies at a time (one process each)")
    parser.add_argument("--budget", type=int, default=None, help="each study's env steps (default: the problem's)")
    parser.add_argument("--report", type=Path, default=None, help="write the report of this folder's studies and stop")
    args = parser.parse_args(argv)
    if args.report is not None:
        print(report(args.report))
        return
    if args.problem is None:
        parser.error("--problem is needed (or --report)")
    problem = smoke_problem() if args.problem == "smoke" else problems()[args.problem]
    if args.budget is not None:
        from dataclasses import replace

        problem = replace(problem, budget=args.budget)
    run_studies(problem, tuple(args.arms), range(args.seeds), args.output, args.workers)


if __name__ == "__main__":
    sys.exit(main())
