"""Learning inside a fixed-rate control loop: a live session stepped against the wall clock.

The loop below is the shape of a controller on a real system: every tick (2 ms at 500 Hz) it reads
the state, sends an action, and the model learns from the tick's outcome; then it waits for the next
tick. Here a simulated task stands in for the system. The loop counts the ticks whose work (act,
the system's step, observe) ended after their deadline, and the ticks where act + observe alone,
the model's part, took longer than the tick. At the end the model is saved, and the session can be
resumed from the file (``--resume``).

    python examples/live_control.py --env HalfCheetah-v5 --hz 500 --seconds 30
    python examples/live_control.py --env HalfCheetah-v5 --seconds 30 --resume live_model.zip

(HalfCheetah-v5 needs MuJoCo: ``pip install 'gymnasium[mujoco]'``; any continuous-control task works.)
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch as th

from sb3_tocla import TOCLA, SpacesEnv


def control_loop(env_id: str, hz: float, seconds: float, model_path: str, resume: str | None, seed: int) -> dict:
    """
    Run the loop for ``seconds`` of wall-clock time at ``hz`` ticks a second; return its figures.

    :param env_id: the gymnasium task that stands in for the system
    :param hz: ticks per second
    :param seconds: how long the loop runs
    :param model_path: where the model is saved at the end
    :param resume: a saved model to go on with, or None for a new one
    :param seed: the seed of the model and of the task
    """
    env = gym.make(env_id)
    if resume is None:
        # the model needs only the system's spaces; its own loop, learn(), is not used
        model = TOCLA("MlpPolicy", SpacesEnv(env.observation_space, env.action_space), recipe="streaming", seed=seed)
    else:
        model = TOCLA.load(resume)
    period = 1.0 / hz
    latencies, late_ticks, ticks, episodes = [], 0, 0, 0
    obs, _ = env.reset(seed=seed)
    with model.live(reset_num_timesteps=resume is None) as session:
        session.reset(obs)
        start = deadline = None
        while start is None or time.perf_counter() - start < seconds:
            began = time.perf_counter()
            action = session.act(obs)  # the model's part, 1 of 2
            acted = time.perf_counter()
            obs, reward, terminated, truncated, info = env.step(action)  # the system's step
            stepped = time.perf_counter()
            session.observe(reward, obs, terminated, truncated and not terminated, info)  # the model's part, 2 of 2
            observed = time.perf_counter()
            if terminated or truncated:
                episodes += 1
                obs, _ = env.reset()
                session.reset(obs)  # learns from the episode's last step
            now = time.perf_counter()
            if start is None:
                # the first tick compiled the kernels (seconds on a cold cache): the clock starts after it
                start, deadline = now, now + period
                continue
            latencies.append((acted - began) + (observed - stepped))
            ticks += 1
            if now > deadline:
                late_ticks += 1
                deadline = now  # a late tick starts the next period from now: no burst to catch up
            else:
                time.sleep(max(0.0, deadline - now - 2e-4))
                while time.perf_counter() < deadline:  # the last fraction of a millisecond, spinning
                    pass
            deadline += period
    model.save(model_path)
    micros = np.asarray(latencies) * 1e6
    return {
        "ticks": ticks,
        "episodes": episodes,
        "late_ticks": late_ticks,
        "model_over_period": int(np.sum(micros > period * 1e6)),
        "act_observe_median_us": float(np.median(micros)),
        "act_observe_p99_us": float(np.percentile(micros, 99)),
        "steps_learned": int(model.num_timesteps),  # the first tick's too
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="HalfCheetah-v5", help="the task standing in for the system")
    parser.add_argument("--hz", type=float, default=500.0, help="ticks per second")
    parser.add_argument("--seconds", type=float, default=30.0, help="wall-clock seconds of the loop")
    parser.add_argument("--save", default="live_model.zip", help="where the model is saved at the end")
    parser.add_argument("--resume", default=None, help="a model saved by an earlier run, to go on with")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    figures = control_loop(args.env, args.hz, args.seconds, args.save, args.resume, args.seed)
    print(
        f"{figures['ticks']} ticks at {args.hz:g} Hz, {figures['episodes']} episodes, {figures['steps_learned']} steps "
        f"learned; late ticks: {figures['late_ticks']}; act + observe over the period: {figures['model_over_period']}; "
        f"act + observe median {figures['act_observe_median_us']:.0f} us, p99 {figures['act_observe_p99_us']:.0f} us"
    )
    return figures


if __name__ == "__main__":
    main()
