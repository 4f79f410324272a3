"""The streaming recipe on the standard continuous-control tasks: the five algorithms, and TOCLA with each piece removed.

Every run trains one algorithm with the streaming recipe (``recipe="streaming"``; StreamAC has it
built in) on one task, with sb3-contrib's ``TimeFeatureWrapper`` on the training and the evaluation
env, and evaluates the deterministic policy over 10 episodes on a separate env (the model's own
normalisation statistics are frozen outside ``learn()``) at every tenth of the budget. One JSON file
per run, written when it ends; finished runs are skipped, so the same command resumes::

    python benchmarks/recipe.py run --output benchmarks/results/recipe --envs Pendulum-v1 InvertedPendulum-v5 \\
        --algos AC CACLA FAC TOCLA StreamAC --seeds 0 1 2 --workers 2
    python benchmarks/recipe.py run --output benchmarks/results/recipe --envs Pendulum-v1 --algos TOCLA \\
        --variants no-layer-norm no-sparse-init adam bound-scaling no-reward-scaling tanh-mean no-time-feature --seeds 0 1 2
    python benchmarks/recipe.py report benchmarks/results/recipe      # writes recipe.md there

Budgets (the issue's): Pendulum-v1 and InvertedPendulum-v5 100k steps, LunarLanderContinuous-v3,
Hopper-v5 and HalfCheetah-v5 300k.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

BUDGETS = {
    "Pendulum-v1": 100_000,
    "InvertedPendulum-v5": 100_000,
    "LunarLanderContinuous-v3": 300_000,
    "Hopper-v5": 300_000,
    "HalfCheetah-v5": 300_000,
}
ALGOS = ("AC", "CACLA", "FAC", "TOCLA", "StreamAC")

#: each recipe piece removed on its own: the arguments that remove it
VARIANTS: dict[str, dict[str, Any]] = {
    "recipe": {},
    "no-layer-norm": dict(policy_kwargs=dict(layer_norm=False)),
    "no-sparse-init": dict(policy_kwargs=dict(init_sparsity=None)),
    # Adam instead of ObGD, at the usual small step sizes (ObGD's alpha = 1 would diverge)
    "adam": dict(
        policy_kwargs=dict(optimizer_class="Adam", optimizer_kwargs={}, critic_optimizer_kwargs={}),
        actor_learning_rate=3e-4,
        critic_learning_rate=1e-3,
    ),
    "bound-scaling": dict(normalize_observations=True),
    "no-reward-scaling": dict(scale_rewards=False),
    "tanh-mean": dict(policy_kwargs=dict(squash_mean=True)),
    "sigma-per-episode": dict(exploration_decay_per="episode", exploration_decay=0.9995),
    "no-time-feature": {},
    # ObGD's alpha of the actor: the CACLA rule's step toward an action closes about 20% of the
    # distance at alpha = 1 (bounded), which makes the mean chase the exploration noise
    "actor-alpha-0.1": dict(actor_learning_rate=0.1),
    "actor-alpha-0.01": dict(actor_learning_rate=0.01),
    "actor-alpha-0.001": dict(actor_learning_rate=0.001),
}
N_EVALUATIONS = 10
EVAL_EPISODES = 10


def run_path(output: Path, env: str, algo: str, variant: str, seed: int) -> Path:
    return output / env / f"{algo}-{variant}" / f"seed_{seed}.json"


def _make_env(env: str, seed: int, time_feature: bool):
    from sb3_contrib.common.wrappers import TimeFeatureWrapper
    from stable_baselines3.common.env_util import make_vec_env

    return make_vec_env(env, 1, seed=seed, wrapper_class=TimeFeatureWrapper if time_feature else None)


def one_run(env: str, algo: str, variant: str, seed: int, steps: int, path: str) -> str:
    """Train, evaluate every tenth of the budget, write the run's JSON (atomically)."""
    import torch

    torch.set_num_threads(1)
    from stable_baselines3.common.evaluation import evaluate_policy

    import sb3_tocla

    kwargs = json.loads(json.dumps(VARIANTS[variant]))  # a copy
    policy_kwargs = kwargs.pop("policy_kwargs", {})
    if policy_kwargs.get("optimizer_class") == "Adam":
        policy_kwargs["optimizer_class"] = torch.optim.Adam
    if algo != "StreamAC":
        kwargs["recipe"] = "streaming"
    time_feature = variant != "no-time-feature"
    model = getattr(sb3_tocla, algo)(
        "MlpPolicy", _make_env(env, seed, time_feature), seed=seed, policy_kwargs=policy_kwargs or None, **kwargs
    )
    eval_env = _make_env(env, 10_000 + seed, time_feature)
    evaluations = []
    train_seconds = 0.0
    error = None
    for k in range(1, N_EVALUATIONS + 1):
        start = time.perf_counter()
        try:
            model.learn(steps * k // N_EVALUATIONS - model.num_timesteps, reset_num_timesteps=k == 1)
        except FloatingPointError as exc:  # DivergenceError: recorded, the run ends there
            error = str(exc)
            break
        finally:
            train_seconds += time.perf_counter() - start
        mean, std = evaluate_policy(model, eval_env, n_eval_episodes=EVAL_EPISODES, deterministic=True)
        evaluations.append([model.num_timesteps, float(mean), float(std)])
    record = dict(
        env=env,
        algo=algo,
        variant=variant,
        seed=seed,
        steps=steps,
        evaluations=evaluations,
        final=evaluations[-1][1] if evaluations and error is None else None,
        error=error,
        train_seconds=train_seconds,
        steps_per_second=model.num_timesteps / train_seconds if train_seconds > 0 else None,
        learner=type(model._learner).__name__,
        version=sb3_tocla.__version__,
        kwargs=repr(VARIANTS[variant]),
    )
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_suffix(".json.partial")
    partial.write_text(json.dumps(record, indent=1))
    os.replace(partial, target)
    return f"{env} {algo}-{variant} seed {seed}: final {record['final']}, {record['steps_per_second']:.0f} steps/s"


def run(args: argparse.Namespace) -> None:
    jobs = []
    for env in args.envs:
        steps = args.steps or BUDGETS[env]
        for variant in args.variants:
            for algo in args.algos:
                for seed in args.seeds:
                    path = run_path(args.output, env, algo, variant, seed)
                    if not path.exists():
                        jobs.append((env, algo, variant, seed, steps, str(path)))
    print(f"{len(jobs)} runs to do", flush=True)
    with ProcessPoolExecutor(args.workers) as pool:
        futures = [pool.submit(one_run, *job) for job in jobs]
        for future in as_completed(futures):
            try:
                print(future.result(), flush=True)
            except Exception as exc:  # one run's failure: the others go on, and it is tried again next time
                print(f"a run failed: {exc!r}", flush=True)


def _load(output: Path) -> list[dict[str, Any]]:
    return [json.loads(p.read_text()) for p in sorted(output.glob("*/*/seed_*.json"))]


def _cell(values: list[float]) -> str:
    if not values:
        return ""
    return f"{np.mean(values):.0f} +- {np.std(values):.0f} ({len(values)})"


def report(output: Path) -> str:
    runs = _load(output)
    lines = [
        "# The streaming recipe: deterministic evaluation return, 10 episodes (mean +- std over seeds, (seeds))",
        "",
        "Written by `python benchmarks/recipe.py report`; the runs by `python benchmarks/recipe.py run`.",
        "",
    ]
    for env in [e for e in BUDGETS if any(r["env"] == e for r in runs)]:
        env_runs = [r for r in runs if r["env"] == env]
        lines += [
            f"## {env} ({BUDGETS[env]:,} steps)",
            "",
            "| algorithm | variant | at 10% | at 50% | final | steps/s | diverged |",
        ]
        lines.append("|---|---|---|---|---|---|---|")
        keys = sorted(
            {(r["algo"], r["variant"]) for r in env_runs}, key=lambda k: (ALGOS.index(k[0]), list(VARIANTS).index(k[1]))
        )
        for algo, variant in keys:
            group = [r for r in env_runs if r["algo"] == algo and r["variant"] == variant]

            def at(fraction: float, group: list[dict[str, Any]] = group) -> list[float]:
                index = round(fraction * N_EVALUATIONS) - 1
                return [r["evaluations"][index][1] for r in group if len(r["evaluations"]) > index]

            finals = [r["final"] for r in group if r["final"] is not None]
            speed = [r["steps_per_second"] for r in group if r["steps_per_second"]]
            diverged = sum(r["error"] is not None for r in group)
            lines.append(
                f"| {algo} | {variant} | {_cell(at(0.1))} | {_cell(at(0.5))} | {_cell(finals)} | "
                f"{np.median(speed):.0f} | {diverged} |"
            )
        lines.append("")
    text = "\n".join(lines)
    (output / "recipe.md").write_text(text)
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    runner = sub.add_parser("run")
    runner.add_argument("--output", type=Path, required=True)
    runner.add_argument("--envs", nargs="+", default=list(BUDGETS), choices=list(BUDGETS))
    runner.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    runner.add_argument("--variants", nargs="+", default=["recipe"], choices=list(VARIANTS))
    runner.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    runner.add_argument("--steps", type=int, default=None, help="override every task's budget (smoke runs)")
    runner.add_argument("--workers", type=int, default=1)
    reporter = sub.add_parser("report")
    reporter.add_argument("output", type=Path)
    args = parser.parse_args()
    if args.command == "run":
        run(args)
    else:
        print(report(args.output))


if __name__ == "__main__":
    main()
