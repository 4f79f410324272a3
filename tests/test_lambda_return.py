"""The K-bounded lambda-return against its definition, computed by brute force."""

import math

import numpy as np
import pytest

from sb3_tocla.common.lambda_return import KBoundedLambdaReturn, OneStepReturn, return_horizon


def brute_force_targets(rewards, values, terminated, gamma, lam, horizon):
    """
    G_p = sum_{k=p}^{h-1} (gamma lam)^(k-p) rho_k + (gamma lam)^(h-p) V(S_h), h = min(p + K, T),
    rho_k = R_{k+1} + gamma (1 - lam) V(S_{k+1}); values[k] is V(S_{k+1}) as observed,
    with V(S_T) = 0 if the episode terminated.
    """
    T = len(rewards)
    v_next = list(values)
    if terminated:
        v_next[-1] = 0.0
    targets = []
    for p in range(T):
        h = min(p + horizon, T)
        g = 0.0
        for k in range(p, h):
            rho = rewards[k] + gamma * (1 - lam) * v_next[k]
            g += (gamma * lam) ** (k - p) * rho
        g += (gamma * lam) ** (h - p) * v_next[h - 1]
        targets.append(g)
    return targets


def run_episode(estimator, rewards, values, terminated):
    out = []
    T = len(rewards)
    for t in range(T):
        last = t == T - 1
        out += estimator.step(rewards[t], values[t], terminated and last, (not terminated) and last)
    return out


@pytest.mark.parametrize("lam", [0.0, 0.04, 0.53, 0.9, 1.0])
@pytest.mark.parametrize("terminated", [True, False])
def test_matches_definition_on_random_episodes(lam, terminated):
    rng = np.random.default_rng(int(lam * 100) + terminated)
    gamma = 0.99
    horizon = return_horizon(gamma, lam)
    estimator = KBoundedLambdaReturn(gamma, lam, horizon)
    # one estimator reused across episodes: it must restart by itself at each episode end
    for length in [1, 2, horizon - 1, horizon, horizon + 1, 3 * horizon + 5, 200, *rng.integers(1, 120, size=10)]:
        length = max(1, int(length))
        rewards = rng.normal(size=length).tolist()
        values = (rng.normal(size=length) * 10).tolist()
        got = run_episode(estimator, rewards, values, terminated)
        expected = brute_force_targets(rewards, values, terminated, gamma, lam, horizon)
        assert [i for i, _ in got] == list(range(length))
        np.testing.assert_allclose([g for _, g in got], expected, rtol=0, atol=1e-9)
        assert len(estimator) == 0


def test_targets_become_ready_k_steps_late():
    estimator = KBoundedLambdaReturn(0.99, 0.9, 40)
    for t in range(100):
        ready = estimator.step(0.0, 1.0, False, False)
        if t < 39:
            assert ready == []
        else:
            assert [i for i, _ in ready] == [t - 39]
    assert len(estimator) == 39


def test_explicit_horizon_shorter_than_derived():
    gamma, lam = 0.95, 0.8
    rng = np.random.default_rng(3)
    for horizon in (1, 2, 5):
        estimator = KBoundedLambdaReturn(gamma, lam, horizon)
        rewards, values = rng.normal(size=30).tolist(), rng.normal(size=30).tolist()
        got = run_episode(estimator, rewards, values, False)
        np.testing.assert_allclose(
            [g for _, g in got], brute_force_targets(rewards, values, False, gamma, lam, horizon), atol=1e-9
        )


def test_lambda_zero_is_td0():
    rng = np.random.default_rng(0)
    gamma = 0.99
    forward, td0 = KBoundedLambdaReturn(gamma, 0.0, 1), OneStepReturn(gamma)
    for terminated in (True, False):
        rewards, values = rng.normal(size=50).tolist(), rng.normal(size=50).tolist()
        a, b = run_episode(forward, rewards, values, terminated), run_episode(td0, rewards, values, terminated)
        assert [i for i, _ in a] == [i for i, _ in b] == list(range(50))
        expected = [r + gamma * v for r, v in zip(rewards, values, strict=True)]
        if terminated:
            expected[-1] = rewards[-1]
        np.testing.assert_allclose([g for _, g in a], expected, atol=1e-12)
        np.testing.assert_allclose([g for _, g in b], expected, atol=1e-12)


def test_reset_forgets_the_episode():
    estimator = KBoundedLambdaReturn(0.99, 0.5, 8)
    for _ in range(5):
        estimator.step(1.0, 3.0, False, False)
    estimator.reset()
    rewards, values = [1.0, 2.0, 3.0], [0.5, 0.1, 0.2]
    got = run_episode(estimator, rewards, values, True)
    np.testing.assert_allclose([g for _, g in got], brute_force_targets(rewards, values, True, 0.99, 0.5, 8), atol=1e-12)


@pytest.mark.parametrize(
    "lam, expected",
    [(0.0413122279, 2), (0.5306405172, 8), (0.9, 40), (0.0, 1), (1.0, 50), (0.999, 50)],
)
def test_horizon_formula(lam, expected):
    assert return_horizon(0.99, lam) == expected


def test_horizon_is_smallest_k_below_eta():
    for lam in np.linspace(0.01, 0.97, 50):
        k = return_horizon(0.99, lam, eta=0.01, max_horizon=10_000)
        decay = 0.99 * lam
        assert decay**k <= 0.01 + 1e-15
        assert k == 1 or decay ** (k - 1) > 0.01
    assert return_horizon(0.99, 0.9, max_horizon=10) == 10
    assert math.isclose(0.99 * 0.9, 0.891)


@pytest.mark.parametrize(
    "kwargs, match",
    [(dict(eta=0.0), "horizon_eta"), (dict(eta=1.0), "horizon_eta"), (dict(max_horizon=0), "max_return_horizon")],
)
def test_horizon_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        return_horizon(0.99, 0.5, **kwargs)


def test_estimator_bad_horizon():
    with pytest.raises(ValueError, match="return_horizon"):
        KBoundedLambdaReturn(0.99, 0.5, 0)
    with pytest.raises(ValueError, match="return_horizon"):
        KBoundedLambdaReturn(0.99, 0.0, 3)
