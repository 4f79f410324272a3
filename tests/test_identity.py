"""Learning, for real: each algorithm solves a small continuous task, and critics bootstrap at time limits."""

import numpy as np
import pytest
import torch as th
from conftest import ALGOS, SMALL_NET, ConstantReward, MoveToTarget
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor


@pytest.mark.parametrize("algo", ALGOS)
def test_learns_move_to_target(algo):
    """Doing nothing scores about -5 and the best policy about -0.6: asking for > -1.2 needs learning."""
    model = algo("MlpPolicy", MoveToTarget(), seed=0, exploration_std=0.5, policy_kwargs=SMALL_NET)
    before, _ = evaluate_policy(model, Monitor(MoveToTarget()), n_eval_episodes=50, deterministic=True)
    model.learn(3000)
    after, _ = evaluate_policy(model, Monitor(MoveToTarget()), n_eval_episodes=50, deterministic=True)
    assert after > -1.2, f"{algo.__name__} return {after:.2f} (before learning {before:.2f})"


@pytest.mark.parametrize("algo", ALGOS)
def test_learns_with_two_envs(algo):
    env = make_vec_env(MoveToTarget, n_envs=2, seed=0)
    model = algo("MlpPolicy", env, seed=1, exploration_std=0.5, policy_kwargs=SMALL_NET)
    model.learn(5000)
    after, _ = evaluate_policy(model, Monitor(MoveToTarget()), n_eval_episodes=50, deterministic=True)
    assert after > -1.2, f"{algo.__name__} return {after:.2f}"


def learn_constant_reward(algo, bootstrap_time_limits: bool):
    # the model and V(s0) after learning ConstantReward's one state, whose episodes are truncated after 5 steps
    model = algo(
        "MlpPolicy",
        ConstantReward(max_steps=5),
        gamma=0.9,
        critic_learning_rate=1e-2,
        bootstrap_time_limits=bootstrap_time_limits,
        seed=0,
        policy_kwargs=SMALL_NET,
    )
    model.learn(3000)
    return model, model.policy.predict_values(th.zeros(1, 1)).item()


@pytest.mark.parametrize("algo", ALGOS)
def test_truncation_bootstraps(algo):
    """
    Reward 1 every step, episodes only ever truncated after 5 steps, one state: with bootstrapping
    at the time limit V(s0) -> 1 / (1 - gamma) = 10. Treating the limit as terminal would give
    about 4 (the mean of the 5-step-truncated discounted returns).
    """
    model, value = learn_constant_reward(algo, bootstrap_time_limits=True)
    assert abs(value - 10.0) < 0.5, f"{algo.__name__}: V(s0) = {value:.3f}"
    assert np.all(model.exploration_stds < 1.0)


@pytest.mark.parametrize("algo", ALGOS)
def test_time_limit_as_terminal(algo):
    """
    bootstrap_time_limits=False (the default, here given explicitly): the 5-step limit ends the return.
    For the one (aliased) state, TD(0)'s
    fixed point is 1 / (1 - 0.9 * 4/5) = 3.57 and the mean Monte Carlo return 2.63 (a lambda-return lies
    between): far from the 10 of bootstrapping.
    """
    _, value = learn_constant_reward(algo, bootstrap_time_limits=False)
    assert 2.4 < value < 4.0, f"{algo.__name__}: V(s0) = {value:.3f}"


class JumpAtTimeLimit(ConstantReward):
    """Observations -1 after a reset and +1 at the last step: the bootstrap must use the +1."""

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed)
        return obs - 1.0, info

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return obs + (1.0 if truncated else -0.5), reward, terminated, truncated, info


@pytest.mark.parametrize("algo", ALGOS)
def test_bootstrap_uses_terminal_observation(algo, monkeypatch):
    model = algo(
        "MlpPolicy",
        JumpAtTimeLimit(max_steps=4),
        critic_learning_rate=1e-12,
        actor_learning_rate=1e-12,
        bootstrap_time_limits=True,
        seed=0,
    )
    seen = []
    make = model._make_return_estimator

    def recording():
        estimator = make()
        step = estimator.step

        def record(reward, next_value, terminated, truncated):
            seen.append((next_value, terminated, truncated))
            return step(reward, next_value, terminated, truncated)

        estimator.step = record
        return estimator

    monkeypatch.setattr(model, "_make_return_estimator", recording)
    model.learn(8)
    v_terminal, v_reset = (model.policy.predict_values(th.tensor([[x]])).item() for x in (1.0, -1.0))
    assert abs(v_terminal - v_reset) > 1e-3
    ends = [s for s in seen if s[2]]
    assert len(ends) == 2 and all(not terminated for _, terminated, _ in ends)
    for next_value, _, _ in ends:
        assert next_value == pytest.approx(v_terminal, abs=1e-6)
