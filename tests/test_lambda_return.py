"""The K-bounded lambda-return against its definition, computed by brute force."""

import math
import sys
from fractions import Fraction

import numpy as np
import pytest

from sb3_tocla import FAC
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


def exact_targets(rewards, values, terminated, gamma, lam, horizon):
    """
    The definition, term by term, in exact rational arithmetic from the float inputs: for each state
    p, ``(G_p, S_p)`` as ``(numerator, denominator)`` integer pairs, S_p being the sum of the
    absolute values of the terms c^(k-p) R_{k+1}, c^(k-p) gamma (1 - lam) V(S_{k+1}) and
    c^(h-p) V(S_h), c = gamma lam.

    Every float is a dyadic rational, so all the terms have power-of-two denominators; they are
    summed as integers over one common denominator D, exactly as ``Fraction`` would sum them but
    without its gcd on numbers of 20,000 bits (c^200 alone has that many), which would take minutes.
    """
    T = len(rewards)
    g, lam_ = Fraction(gamma), Fraction(lam)
    c, w = g * lam_, g * (1 - lam_)
    r = [Fraction(x) for x in rewards]
    v = [Fraction(x) for x in values]  # v[k] is V(S_{k+1})
    if terminated:
        v[-1] = Fraction(0)
    wv = [w * x for x in v]
    n_max = min(horizon, T)
    # c^j = c_num^j / c_den^j in lowest terms; over the common c_den^n_max its numerator is pow_int[j]
    pow_int = [c.numerator**j * c.denominator ** (n_max - j) for j in range(n_max + 1)]
    d_rest = max(x.denominator for x in r + v + wv)  # all powers of two: the largest is their lcm
    r_int, v_int, wv_int = ([x.numerator * (d_rest // x.denominator) for x in xs] for xs in (r, v, wv))
    denominator = c.denominator**n_max * d_rest
    out = []
    for p in range(T):
        h = min(p + horizon, T)
        g_num = s_num = 0
        for k in range(p, h):
            a = pow_int[k - p]
            g_num += a * (r_int[k] + wv_int[k])
            s_num += a * (abs(r_int[k]) + abs(wv_int[k]))
        g_num += pow_int[h - p] * v_int[h - 1]
        s_num += pow_int[h - p] * abs(v_int[h - 1])
        out.append(((g_num, denominator), (s_num, denominator)))
    return out


def relative_errors(got, rewards, values, terminated, gamma, lam, horizon):
    """|G - G_exact| / max(S, tiny) for each target, exactly rounded to a float."""
    errors = []
    for (_, target), ((g_num, den), (s_num, _)) in zip(
        got, exact_targets(rewards, values, terminated, gamma, lam, horizon), strict=True
    ):
        if not math.isfinite(target):
            errors.append(math.inf)
            continue
        t_num, t_den = Fraction(target).as_integer_ratio()
        error = abs(t_num * den - g_num * t_den) / (t_den * den)  # int / int rounds correctly
        errors.append(error / max(s_num / den, sys.float_info.min))
    return errors


def check_against_exact(estimator, rng, lengths, terminated, *, positive=False):
    """
    Feed one estimator (reused: it must restart by itself) episodes of the given lengths and check
    every target against the exact definition: |G - G_exact| <= 1e-9 max(S, tiny), S the sum of the
    absolute values of the terms. Scaling by S rather than |G_exact| is needed because random signs
    make the terms cancel now and then, and no float sum keeps a relative error bound through
    cancellation; with ``positive`` rewards and values every term is >= 0, S = G_exact, and the
    check is the plain relative one, |G - G_exact| <= 1e-9 |G_exact|.
    """
    gamma, lam, horizon = estimator.gamma, estimator.td_lambda, estimator.horizon
    worst = 0.0
    for length in lengths:
        if positive:
            rewards, values = rng.uniform(0, 1, size=length).tolist(), rng.uniform(0, 10, size=length).tolist()
        else:
            rewards, values = rng.normal(size=length).tolist(), (rng.normal(size=length) * 10).tolist()
        got = run_episode(estimator, rewards, values, terminated)
        assert [i for i, _ in got] == list(range(length))
        assert len(estimator) == 0
        errors = relative_errors(got, rewards, values, terminated, gamma, lam, horizon)
        worst = max(worst, *errors)
        assert worst <= 1e-9, f"gamma {gamma!r} lambda {lam!r} K {horizon} T {length}: relative error {worst:.3g}"
    return worst


def lengths_around(horizon, rng):
    """Episode lengths shorter than K, equal, longer and much longer."""
    lengths = [
        1,
        2,
        horizon - 1,
        horizon,
        horizon + 1,
        2 * horizon + 3,
        3 * horizon + 7,
        int(rng.integers(1, 4 * horizon + 2)),
    ]
    return [n for n in lengths if n >= 1]


def random_gamma_lambda(rng):
    """gamma and lambda uniform in [0, 1], each exactly 0 or 1 a fifth of the time."""
    return [float(rng.choice([0.0, 1.0])) if rng.random() < 0.2 else float(rng.random()) for _ in range(2)]


@pytest.mark.parametrize("seed", range(12))
def test_exact_for_random_horizon(seed):
    """Random gamma, lambda (endpoints included) and K in 1..100, terminated and truncated."""
    rng = np.random.default_rng(1000 + seed)
    gamma, lam = random_gamma_lambda(rng)
    horizon = 1 if gamma * lam == 0.0 else int(rng.integers(1, 101))
    for terminated in (True, False):
        estimator = KBoundedLambdaReturn(gamma, lam, horizon)
        check_against_exact(estimator, rng, lengths_around(horizon, rng), terminated)
        check_against_exact(estimator, rng, lengths_around(horizon, rng), terminated, positive=True)


@pytest.mark.parametrize("seed", range(8))
def test_exact_for_derived_horizon(seed):
    """K from return_horizon, with small and tiny eta and a cap of 100."""
    rng = np.random.default_rng(2000 + seed)
    gamma, lam = random_gamma_lambda(rng)
    eta = float(rng.choice([0.01, 1e-6, 1e-12]))
    horizon = return_horizon(gamma, lam, eta=eta, max_horizon=100)
    for terminated in (True, False):
        estimator = KBoundedLambdaReturn(gamma, lam, horizon)
        check_against_exact(estimator, rng, lengths_around(horizon, rng), terminated)
        check_against_exact(estimator, rng, lengths_around(horizon, rng), terminated, positive=True)


@pytest.mark.parametrize(
    "gamma, lam, horizon",
    [
        # relative errors measured on the former running return, shifted by dividing by gamma lambda
        (0.5, 0.1, 25),  # 2e39
        (0.99, 0.0413122279, 16),  # FAC's lambda with K = 16: 3.6e25
        (0.99, 0.5306405172, 50),  # TOCLA's lambda with K = 50: 0.14
        (1.0, 1.0, 200),  # no decay: plain sums of up to K rewards
        (1.0, 0.0, 1),
        (0.0, 1.0, 1),
        (0.0, 0.0, 1),
        (0.99, 1.0, 120),
        (1.0, 0.3, 40),
        (1e-3, 1e-3, 60),  # c^59 is far below the smallest float
    ],
)
def test_exact_for_measured_and_extreme_cases(gamma, lam, horizon):
    """Cases the former estimator got wrong, the endpoints of gamma and lambda, and episodes of 1000 steps."""
    rng = np.random.default_rng(7)
    for terminated in (True, False):
        estimator = KBoundedLambdaReturn(gamma, lam, horizon)
        lengths = [*lengths_around(horizon, rng), 1000]
        check_against_exact(estimator, rng, lengths, terminated)
        check_against_exact(estimator, rng, lengths, terminated, positive=True)


def test_fac_learns_with_a_horizon_longer_than_the_episode():
    """
    MountainCarContinuous-v0's episodes last 999 steps: with K = 1000 (used as given, not capped by
    max_return_horizon) no target is ready before the episode ends, and each end hands out 999 of
    them at once. A running return shifted by dividing by gamma lambda overflowed there, and the
    actor's loss became NaN.
    """
    model = FAC("MlpPolicy", "MountainCarContinuous-v0", return_horizon=1000, policy_kwargs=dict(net_arch=[32, 32]), seed=0)
    assert model.return_horizon == 1000
    model.learn(2500)
    assert model.num_timesteps == 2500
    assert all(math.isfinite(p.abs().max().item()) for p in model.policy.parameters())


# ---- the compiled estimators: the same targets, bit for bit ----------------------------------------


def compiled_stream(gamma, lam, horizon, transitions, state=None):
    """The compiled K-bounded return's ready (index, target) pairs of each transition."""
    from sb3_tocla.common.fast_lambda_return import KBoundedState, kbounded_step

    if state is None:
        state = KBoundedState.of(KBoundedLambdaReturn(gamma, lam, horizon))
    indices, targets = np.zeros(horizon + 1, np.int64), np.zeros(horizon + 1)
    out = []
    for reward, value, terminated, truncated in transitions:
        n = kbounded_step(
            state.front_b, state.front_a, state.back, state.maps, state.sizes, reward, value, terminated, truncated,
            gamma * lam, gamma * (1.0 - lam), horizon, indices, targets,
        )  # fmt: skip
        out.append([(int(i), float(g)) for i, g in zip(indices[:n], targets[:n], strict=True)])
    return out, state


def random_transitions(rng, n):
    """Episodes of random lengths ending by termination or truncation, rewards and values of many magnitudes."""
    transitions = []
    for _ in range(n):
        scale = 10.0 ** rng.integers(-3, 4)
        end = rng.random()
        transitions.append((rng.normal() * scale, rng.normal() * scale, end < 0.04, 0.04 <= end < 0.08))
    return transitions


@pytest.mark.parametrize("horizon", [1, 2, 3, 7, 20])
@pytest.mark.parametrize("seed", range(3))
def test_compiled_kbounded_return_equals_the_python_one(horizon, seed):
    rng = np.random.default_rng(seed)
    gamma, lam = float(rng.uniform(0.9, 1.0)), float(rng.uniform(0.1, 1.0))
    transitions = random_transitions(rng, 600)
    python = KBoundedLambdaReturn(gamma, lam, horizon)
    expected = [python.step(*t) for t in transitions]
    got, _ = compiled_stream(gamma, lam, horizon, transitions)
    assert got == expected  # the same indices and float64 targets, exactly
    assert sum(map(len, got)) + len(python) == len(transitions)  # each state's target once (or still waiting)


def test_compiled_kbounded_state_converts_both_ways_mid_episode():
    from sb3_tocla.common.fast_lambda_return import KBoundedState

    rng = np.random.default_rng(7)
    gamma, lam, horizon = 0.99, 0.8, 5
    first = random_transitions(rng, 53) + [(1.0, 2.0, False, False)] * 3  # ends with states waiting
    rest = random_transitions(rng, 200)
    python = KBoundedLambdaReturn(gamma, lam, horizon)
    for t in first:
        python.step(*t)
    assert len(python) > 0  # mid-episode, states waiting
    got, state = compiled_stream(gamma, lam, horizon, rest, KBoundedState.of(python))
    back = KBoundedLambdaReturn(gamma, lam, horizon)
    state.into(back)
    assert got == [python.step(*t) for t in rest]
    assert (back._front, back._back, back._back_b, back._back_a, back._oldest) == (
        python._front,
        python._back,
        python._back_b,
        python._back_a,
        python._oldest,
    )


def test_compiled_one_step_target_equals_the_python_one():
    from sb3_tocla.common.fast_lambda_return import one_step_target

    rng = np.random.default_rng(3)
    python = OneStepReturn(0.97)
    for reward, value, terminated, truncated in random_transitions(rng, 300):
        [(_, expected)] = python.step(reward, value, terminated, truncated)
        assert one_step_target(reward, value, terminated, 0.97) == expected
