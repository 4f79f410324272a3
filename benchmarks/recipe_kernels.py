"""Steps per second of the streaming recipe's learner calls: ObGDLearner (autograd) against CompiledObGDLearner.

One env, a TD(0)-like step as the online loop makes it with StreamAC's settings: ``means`` on one
observation, ``values`` on two (S' and S), ``critic_step`` and ``score_step`` on one sample, with
eligibility traces (decay 0.792 = 0.99 x 0.8), a learned standard deviation and running
normalisation of observations, on the recipe's policy (128-128, layer norm, LeakyReLU, sparse
initialisation, ObGD) for 17-dimensional observations and 6-dimensional actions (HalfCheetah's).
Only the four learner calls are timed (the statistics' update and the random inputs are not). The
two learners run in one process, interleaved, for several rounds; the median of each is printed,
with their ratio.

    OMP_NUM_THREADS=1 python benchmarks/recipe_kernels.py [--rounds 3] [--steps 400]
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time

import numpy as np
import torch as th

th.set_num_threads(1)

from gymnasium import spaces  # noqa: E402

from sb3_tocla.common.compiled_obgd import CompiledObGDLearner  # noqa: E402
from sb3_tocla.common.learners import Learner, ObGDLearner  # noqa: E402
from sb3_tocla.common.online import flush_denormals  # noqa: E402
from sb3_tocla.common.policies import OnlineActorCriticPolicy  # noqa: E402
from sb3_tocla.common.recipes import recipe_policy_kwargs  # noqa: E402

OBS_DIM, ACT_DIM, TRACE_DECAY = 17, 6, 0.792


def make_policy(seed: int = 0) -> OnlineActorCriticPolicy:
    th.manual_seed(seed)
    return OnlineActorCriticPolicy(
        spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32),
        spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32),
        lambda _: 1.0,
        lambda _: 1.0,
        **recipe_policy_kwargs("streaming", True, dict(normalize_observations="running")),
    )


def steps_per_second(learner: Learner, steps: int, seed: int) -> float:
    """Run ``steps`` TD(0)-like steps; return steps per second of the learner calls alone."""
    rng = np.random.default_rng(seed)
    policy = learner.policy
    obs = rng.normal(size=(1, OBS_DIM)).astype(np.float32)
    elapsed = 0.0
    with flush_denormals():
        for step in range(steps):
            next_obs = rng.normal(size=(1, OBS_DIM)).astype(np.float32)
            noise = rng.normal(size=(1, ACT_DIM)).astype(np.float32)
            reward = float(rng.normal())
            policy.update_observation_statistics(next_obs)
            start = time.perf_counter()
            means, _ = learner.means(obs)
            actions = means + learner.stds * noise
            values, _ = learner.values(np.concatenate([next_obs, obs]))
            target = np.array([reward + 0.99 * values[0]])
            value = learner.critic_step(obs, target)
            learner.score_step(obs, actions, target - value, np.ones(1), 0.01, 1)
            elapsed += time.perf_counter() - start
            if step % 200 == 199:
                learner.episode_ended()
            obs = next_obs
    return steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=400, help="steps of the autograd learner per round (x10 compiled)")
    args = parser.parse_args()

    policy = make_policy()
    learners = {
        "ObGDLearner": ObGDLearner(copy.deepcopy(policy), TRACE_DECAY),
        "CompiledObGDLearner": CompiledObGDLearner(copy.deepcopy(policy), TRACE_DECAY),
    }
    repeats = {"ObGDLearner": 1, "CompiledObGDLearner": 10}
    for learner in learners.values():  # warm-up: kernels loaded or compiled, traces created
        steps_per_second(learner, 20, seed=0)
    rates: dict[str, list[float]] = {name: [] for name in learners}
    for round_ in range(args.rounds):
        for name, learner in learners.items():
            rates[name].append(steps_per_second(learner, args.steps * repeats[name], seed=1 + round_))
    medians = {name: statistics.median(r) for name, r in rates.items()}
    for name, r in rates.items():
        print(f"{name:>20}: median {medians[name]:8.0f} steps/s  (rounds: {', '.join(f'{x:.0f}' for x in r)})")
    print(f"{'ratio':>20}: {medians['CompiledObGDLearner'] / medians['ObGDLearner']:.1f}x")


if __name__ == "__main__":
    main()
