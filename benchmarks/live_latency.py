"""The per-step latency of a live session (act + observe) next to learn()'s own cost and SB3's only way.

For each task and each of the five algorithms, with the paper's settings (AC, CACLA, FAC, TOCLA:
400-300 networks, Adam) and with the streaming recipe (StreamAC has it built in), interleaved rounds time:

- **session**: ``model.live()`` driving the task by hand; each step's act() plus observe() (plus
  reset() at an episode end, which learns from the episode's last step), the env's own step left
  out: the median and the 99th percentile in microseconds, and the mean;
- **learn()**: ``model.learn(steps)`` on the same task, its wall time per step minus the env's own
  step time (a wrapper inside the Monitor times every ``step`` and ``reset``): the mean per step;
- **SB3**: SAC and A2C (SB3's defaults; SAC's learning starting after 100 steps) driven the only
  way SB3 offers, ``model.learn(1, reset_num_timesteps=False)`` in a loop, each call's time minus
  the env's time in it: median and p99 per call (A2C's call collects its ``n_steps`` = 5 steps and trains).

One torch thread, warm caches (a warm-up run first). The machines are noisy: the table gives medians
over rounds, and the ratio ``session / learn()`` is the median of the per-round ratios.

    python benchmarks/live_latency.py --envs HalfCheetah-v5 MountainCarContinuous-v0 --rounds 3 \\
        --output benchmarks/results/live_latency.json
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time

import gymnasium as gym
import numpy as np
import torch

torch.set_num_threads(1)

from stable_baselines3 import A2C, SAC  # noqa: E402
from steps_per_second import _cpu  # noqa: E402  (this folder's script: the machine's CPU name)

from sb3_tocla import AC, CACLA, FAC, TOCLA, StreamAC  # noqa: E402

ALGORITHMS = {"AC": AC, "CACLA": CACLA, "FAC": FAC, "TOCLA": TOCLA, "StreamAC": StreamAC}


class TimedEnv(gym.Wrapper):
    """Adds the wall time of every ``step`` and ``reset`` of the env it wraps to ``seconds``."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.seconds = 0.0

    def step(self, action):
        start = time.perf_counter()
        out = self.env.step(action)
        self.seconds += time.perf_counter() - start
        return out

    def reset(self, **kwargs):
        start = time.perf_counter()
        out = self.env.reset(**kwargs)
        self.seconds += time.perf_counter() - start
        return out


def _model(algo: str, recipe: bool, env: gym.Env, seed: int):
    settings = {} if algo == "StreamAC" or not recipe else {"recipe": "streaming"}
    return ALGORITHMS[algo]("MlpPolicy", env, seed=seed, **settings)


def session_latency(algo: str, recipe: bool, env_id: str, steps: int, warmup: int, seed: int) -> dict:
    """act + observe (+ reset at an episode end) per step of a session, the env's step left out."""
    env = gym.make(env_id)
    model = _model(algo, recipe, gym.make(env_id), seed)
    times = np.empty(steps)
    with model.live() as session:
        obs, _ = env.reset(seed=seed)
        session.reset(obs)
        for i in range(warmup + steps):
            start = time.perf_counter()
            action = session.act(obs)
            acted = time.perf_counter()
            obs, reward, terminated, truncated, info = env.step(action)
            stepped = time.perf_counter()
            session.observe(reward, obs, terminated, truncated and not terminated, info)
            if terminated or truncated:
                obs, _ = env.reset()
                session.reset(obs)
            observed = time.perf_counter()
            if i >= warmup:
                times[i - warmup] = (acted - start) + (observed - stepped)
    micros = times * 1e6
    return {"median_us": float(np.median(micros)), "p99_us": float(np.percentile(micros, 99)), "mean_us": float(micros.mean())}


def learn_cost(algo: str, recipe: bool, env_id: str, steps: int, warmup: int, seed: int) -> dict:
    """learn()'s wall time per step minus the env's own step and reset time."""
    env = TimedEnv(gym.make(env_id))
    model = _model(algo, recipe, env, seed)
    model.learn(warmup)
    env.seconds = 0.0
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    wall = time.perf_counter() - start
    return {"mean_us": (wall - env.seconds) / steps * 1e6, "env_us": env.seconds / steps * 1e6}


def sb3_loop(name: str, env_id: str, calls: int, seed: int) -> dict:
    """SB3's ``learn(1, reset_num_timesteps=False)`` in a loop: each call's time minus the env's."""
    env = TimedEnv(gym.make(env_id))
    model = SAC("MlpPolicy", env, learning_starts=100, seed=seed) if name == "SAC" else A2C("MlpPolicy", env, seed=seed)
    model.learn(200)
    times = np.empty(calls)
    steps_before = model.num_timesteps
    for i in range(calls):
        env.seconds = 0.0
        start = time.perf_counter()
        model.learn(1, reset_num_timesteps=False)
        times[i] = time.perf_counter() - start - env.seconds
    micros = times * 1e6
    per_call_steps = (model.num_timesteps - steps_before) / calls
    return {
        "median_us": float(np.median(micros)),
        "p99_us": float(np.percentile(micros, 99)),
        "mean_us": float(micros.mean()),
        "steps_per_call": per_call_steps,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["HalfCheetah-v5", "MountainCarContinuous-v0"])
    parser.add_argument("--algos", nargs="+", default=list(ALGORITHMS), choices=list(ALGORITHMS))
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=3000, help="timed steps of each session and learn()")
    parser.add_argument("--warmup", type=int, default=300)
    parser.add_argument("--sb3-calls", type=int, default=300, help="timed learn(1) calls of SAC and A2C")
    parser.add_argument("--no-sb3", action="store_true", help="leave SAC's and A2C's loops out")
    parser.add_argument("--output", default=None)
    args = parser.parse_args(argv)

    configs = [(algo, recipe) for recipe in (False, True) for algo in args.algos if recipe or algo != "StreamAC"]
    rounds: list[dict] = []
    for r in range(args.rounds):
        measured: dict = {}
        for env_id in args.envs:
            for algo, recipe in configs:
                key = f"{env_id}/{algo}/{'recipe' if recipe else 'paper'}"
                session = session_latency(algo, recipe, env_id, args.steps, args.warmup, seed=r)
                learned = learn_cost(algo, recipe, env_id, args.steps, args.warmup, seed=r)
                measured[key] = {"session": session, "learn": learned}
                print(
                    f"round {r} {key}: session median {session['median_us']:.0f} us p99 {session['p99_us']:.0f} us "
                    f"mean {session['mean_us']:.0f} us; learn() {learned['mean_us']:.0f} us/step "
                    f"(env {learned['env_us']:.0f} us)",
                    flush=True,
                )
            if not args.no_sb3:
                for name in ("SAC", "A2C"):
                    loop = sb3_loop(name, env_id, args.sb3_calls, seed=r)
                    measured[f"{env_id}/{name}/learn(1)"] = loop
                    print(
                        f"round {r} {env_id}/{name} learn(1): median {loop['median_us']:.0f} us, p99 {loop['p99_us']:.0f} us"
                    )
        rounds.append(measured)

    summary: dict = {}
    for key in rounds[0]:
        entries = [m[key] for m in rounds]
        if "session" in entries[0]:
            summary[key] = {
                "session_median_us": float(np.median([e["session"]["median_us"] for e in entries])),
                "session_p99_us": float(np.median([e["session"]["p99_us"] for e in entries])),
                "session_mean_us": float(np.median([e["session"]["mean_us"] for e in entries])),
                "learn_us": float(np.median([e["learn"]["mean_us"] for e in entries])),
                "env_us": float(np.median([e["learn"]["env_us"] for e in entries])),
                "median_over_learn": float(np.median([e["session"]["median_us"] / e["learn"]["mean_us"] for e in entries])),
                "mean_over_learn": float(np.median([e["session"]["mean_us"] / e["learn"]["mean_us"] for e in entries])),
            }
        else:
            summary[key] = {name: float(np.median([e[name] for e in entries])) for name in entries[0]}
    print(json.dumps(summary, indent=1))
    if args.output:
        record = {
            "command": "python benchmarks/live_latency.py " + " ".join(argv if argv is not None else sys.argv[1:]),
            "machine": {"cpu": _cpu(), "python": platform.python_version(), "torch": torch.__version__},
            "rounds": rounds,
            "summary": summary,
        }
        with open(args.output, "w") as f:
            json.dump(record, f, indent=1)


if __name__ == "__main__":
    main()
