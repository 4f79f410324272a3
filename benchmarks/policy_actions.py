"""Where a trained policy's actions lie in the action box: at its bounds, or inside.

Reads a suite folder of ``python -m sb3_tocla.zoo.comparison --suite``, loads each finished run's
final model (``<env>_1/<env>.zip``, which the runs keep on the machine that trained them: models
are not committed), plays deterministic episodes on the task (with the run's ``env_wrapper``, and
its ``vecnormalize.pkl`` if it has one) and prints the mean absolute action (scaled so that the
bounds are -1 and 1), the share of action components within ``atol`` of a bound, the return and
the episode length. A policy that holds every action at its bound and does not move scores the
control cost exactly (HalfCheetah-v5 -0.6 a step, Ant-v5 -4): the return alone does not say so.
Writes the figures to a JSON file. When no run matches (a wrong --folder, no runs of --algos there) it
says what it looked for and where, and exits with status 1.

    python benchmarks/policy_actions.py --folder results/benchmark \\
        --envs HalfCheetah-v5 Ant-v5 --algos ac_paper cacla_paper fac_paper tocla_paper
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import yaml
from rl_zoo3.utils import get_wrapper_class
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_tocla.zoo import ALGORITHMS, layout
from sb3_tocla.zoo import suite as suite_tasks


def action_figures(actions: np.ndarray, low: np.ndarray, high: np.ndarray, atol: float = 1e-3) -> dict[str, float]:
    """
    Where actions lie in a box.

    :param actions: the actions, steps x action dimensions
    :param low: the box's lower bounds
    :param high: the box's upper bounds
    :param atol: how near a bound, in the action's own units, counts as at it
    :return: ``mean_abs`` (the mean absolute action scaled to [-1, 1] by the bounds) and
        ``at_bound`` (the share of components within ``atol`` of either bound)
    """
    actions = np.atleast_2d(np.asarray(actions, dtype=float))
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    if actions.shape[1:] != low.shape or low.shape != high.shape:
        raise ValueError(f"actions of shape {actions.shape[1:]} do not match bounds of shape {low.shape}")
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
        raise ValueError("the bounds must be finite, with high > low in every dimension")
    if atol < 0:
        raise ValueError(f"atol must be >= 0, got {atol}")
    scaled = 2.0 * (actions - low) / (high - low) - 1.0
    at_bound = np.isclose(actions, low, rtol=0.0, atol=atol) | np.isclose(actions, high, rtol=0.0, atol=atol)
    return {"mean_abs": float(np.abs(scaled).mean()), "at_bound": float(at_bound.mean())}


def _hyperparams(log: Path, env: str) -> dict[str, Any]:
    # the settings the Zoo saved beside the run (an OrderedDict dumped by PyYAML)
    config = log / env / "config.yml"
    with open(config) as file:
        return dict(yaml.load(file, Loader=yaml.UnsafeLoader))


def play(model_path: Path, algo: str, env: str, episodes: int = 1, seed: int = 0) -> dict[str, float]:
    """
    Play a saved model deterministically and read its actions.

    :param model_path: the run's ``<env>_1/<env>.zip``
    :param algo: the run's Zoo name (``tocla``, ``tocla_paper``, ...)
    :param env: the environment id
    :param episodes: how many episodes
    :param seed: the seed of the first episode's reset
    :return: :func:`action_figures` of every step's action, with ``return`` and ``length`` (means over
        the episodes)
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    log = model_path.parent
    wrapper = get_wrapper_class(_hyperparams(log, env))

    def make() -> gym.Env:
        # as the Zoo builds it: the Monitor (which records the episode's return) inside the wrappers
        monitored = Monitor(gym.make(env))
        return wrapper(monitored) if wrapper is not None else monitored

    venv = DummyVecEnv([make])
    statistics = log / env / "vecnormalize.pkl"
    if statistics.exists():
        venv = VecNormalize.load(str(statistics), venv)
        venv.training, venv.norm_reward = False, False
    model = ALGORITHMS[layout.zoo_algo(algo)].load(model_path, device="cpu")
    actions, returns, lengths = [], [], []
    venv.seed(seed)
    obs = venv.reset()
    while len(returns) < episodes:
        action, _ = model.predict(obs, deterministic=True)
        actions.append(action[0])
        obs, _, dones, infos = venv.step(action)
        if dones[0]:
            returns.append(infos[0]["episode"]["r"])
            lengths.append(infos[0]["episode"]["l"])
    venv.close()
    space = venv.action_space
    figures = action_figures(np.array(actions), space.low, space.high)
    figures.update({"return": float(np.mean(returns)), "length": float(np.mean(lengths))})
    return figures


def _run_folders(task: Path, algo: str) -> list[tuple[str, Path]]:
    # (seed_<s>, the run's folder) of an algorithm in a task's comparison folder, seed by seed
    seeds = sorted(int(path.name.split("_")[1]) for path in task.glob("runs/seed_*"))
    return [(f"seed_{seed}", layout.run_folder(task, seed, algo)) for seed in seeds]


def _nothing_found(folder: Path, envs: list[str], algos: list[str]) -> str:
    # what was looked for and where, and what the folder holds instead: a typo, other algorithms' runs, no models
    wanted = f"no finished run with its model of {', '.join(algos)} on {', '.join(envs)} in {folder}"
    if not folder.is_dir():
        return f"{wanted}: it is not a folder"
    finished = [
        (algo, env)
        for env in envs
        for algo in dict.fromkeys([*algos, *layout.ALGOS])
        if any((run / "run.json").exists() for _, run in _run_folders(folder / env, algo))
    ]
    asked = [f"{algo} on {env}" for algo, env in finished if algo in algos]
    others = [f"{algo} on {env}" for algo, env in finished if algo not in algos]
    if asked:
        return f"{wanted}: the finished runs of {', '.join(asked)} have no <env>_1/<env>.zip (models stay where they trained)"
    if others:
        return f"{wanted}: it holds finished runs of {', '.join(others)} only (--algos chooses)"
    return f"{wanted}: it holds no finished run of these tasks (<env>/runs/seed_<s>/<algo>/run.json)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--folder", type=Path, default=Path("results/benchmark"), help="the suite's folder")
    parser.add_argument("--envs", nargs="+", default=list(suite_tasks.SUITE), help="the tasks")
    parser.add_argument("--algos", nargs="+", default=list(layout.PAPER_VARIANTS), help="the algorithms' Zoo names")
    parser.add_argument("--episodes", type=int, default=1, help="deterministic episodes a run")
    parser.add_argument("--output", type=Path, default=None, help="the JSON file of the figures")
    args = parser.parse_args()
    torch.set_num_threads(1)
    figures: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    for env in args.envs:
        for algo in args.algos:
            for seed, run_folder in _run_folders(args.folder / env, algo):
                model_path = layout.zoo_log(run_folder, env) / f"{env}.zip"
                if not (run_folder / "run.json").exists() or not model_path.exists():
                    continue
                f = play(model_path, algo, env, episodes=args.episodes)
                figures.setdefault(env, {}).setdefault(algo, {})[seed] = f
                print(
                    f"{env:26s} {algo:12s} {seed}: return {f['return']:9,.0f}, length {f['length']:6,.0f}, "
                    f"mean |action| {f['mean_abs']:.3f}, at a bound {f['at_bound']:.1%}"
                )
    if not figures:
        raise SystemExit(_nothing_found(args.folder, args.envs, args.algos))
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps(figures, indent=1) + "\n")


if __name__ == "__main__":
    main()
