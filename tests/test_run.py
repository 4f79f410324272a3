"""Each algorithm runs in the set-ups SB3 users have: 1 and 2 envs, VecNormalize, float32 and float64."""

import itertools

import numpy as np
import pytest
from conftest import ALGOS, SMALL_NET, MoveToTarget
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_tocla import AC, CACLA, FAC, TOCLA
from sb3_tocla.common.policies import observation_scaling


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("n_envs", [1, 2])
def test_run_mountain_car(algo, n_envs):
    env = make_vec_env("MountainCarContinuous-v0", n_envs=n_envs, seed=0)
    model = algo("MlpPolicy", env, seed=0, policy_kwargs=SMALL_NET)
    model.learn(300)
    assert model.num_timesteps >= 300
    assert model.exploration_stds.shape == (n_envs,)
    assert model._n_updates > 0


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_dtypes(algo, dtype):
    model = algo("MlpPolicy", MoveToTarget(dtype=dtype), seed=0, policy_kwargs=SMALL_NET)
    model.learn(50)
    action, _ = model.predict(np.array([0.3], dtype=dtype), deterministic=True)
    assert action.shape == (1,)


@pytest.mark.parametrize("algo", ALGOS)
def test_vec_normalize(algo):
    env = VecNormalize(DummyVecEnv([MoveToTarget, MoveToTarget]), gamma=0.99)
    model = algo("MlpPolicy", env, normalize_observations=False, seed=0, policy_kwargs=SMALL_NET)
    model.learn(100)
    assert model._last_original_obs is not None
    assert env.obs_rms.count > 100


@pytest.mark.parametrize("algo", [FAC, TOCLA])
def test_forward_td_windows_per_env(algo):
    """Each env has its own window: after 5 steps of 2 envs with K = 8, each holds 5 pending states."""
    env = make_vec_env(MoveToTarget, n_envs=2, env_kwargs=dict(max_steps=50), seed=0)
    model = algo("MlpPolicy", env, td_lambda=0.5306405172, seed=0, policy_kwargs=SMALL_NET)
    assert model.return_horizon == 8
    model.learn(10)
    assert [len(w) for w in model._return_estimators] == [5, 5]
    assert [len(p) for p in model._pending] == [5, 5]
    assert model._n_updates == 0
    model.learn(20, reset_num_timesteps=False)
    # from the 8th step on every step updates one state per env, as one batch of 2
    assert [len(w) for w in model._return_estimators] == [7, 7]
    assert model._n_updates == 15 - 7


def test_episode_end_flushes_the_window():
    model = TOCLA("MlpPolicy", MoveToTarget(max_steps=5), td_lambda=0.9, seed=0, policy_kwargs=SMALL_NET)
    assert model.return_horizon == 40
    model.learn(5)
    # the 5-step episode is shorter than K: all 5 states are updated, one optimiser step each, at its end
    assert model._n_updates == 5 and len(model._return_estimators[0]) == 0
    assert model._episode_num == 1


@pytest.mark.parametrize("algo", [FAC, TOCLA])
def test_explicit_return_horizon(algo):
    model = algo("MlpPolicy", MoveToTarget(), td_lambda=0.9, return_horizon=3, seed=0, policy_kwargs=SMALL_NET)
    assert model.return_horizon == 3
    assert algo("MlpPolicy", MoveToTarget(), td_lambda=0.0).return_horizon == 1
    assert algo("MlpPolicy", MoveToTarget(), td_lambda=0.9, max_return_horizon=10).return_horizon == 10


@pytest.mark.parametrize("algo", [ALGOS[1], TOCLA])
def test_variance_scaled(algo):
    model = algo("MlpPolicy", MoveToTarget(), variance_scaled=True, seed=0, policy_kwargs=SMALL_NET)
    model.learn(200)
    assert model._delta_variance != 1.0
    # CACLA+Var repeats steps: there can be more actor steps than critic steps, never fewer positives
    assert model._n_actor_updates > 0


def test_exploration_schedule():
    env = make_vec_env(MoveToTarget, n_envs=2, seed=0)
    model = TOCLA("MlpPolicy", env, exploration_std=0.8, exploration_decay=0.5, exploration_std_min=0.3, seed=0)
    model.learn(20)  # 10 steps per env: one finished episode each
    np.testing.assert_allclose(model.exploration_stds, [0.4, 0.4])
    model.learn(20, reset_num_timesteps=False)
    np.testing.assert_allclose(model.exploration_stds, [0.3, 0.3])
    assert model.policy.exploration_std == pytest.approx(0.3)


def test_predict_deterministic_is_actor_mean():
    import torch as th

    model = TOCLA("MlpPolicy", "MountainCarContinuous-v0", seed=0)
    model.learn(100)
    obs = np.array([[-0.5, 0.01], [0.3, -0.04]], dtype=np.float32)
    action, _ = model.predict(obs, deterministic=True)
    with th.no_grad():
        mean = model.policy.actor_mean(model.policy.scale_observation(th.as_tensor(obs))).numpy()
    np.testing.assert_allclose(action, mean, rtol=1e-6)
    stochastic = np.array([model.predict(obs[0])[0] for _ in range(200)])
    assert stochastic.std() > 0.1
    assert np.all(np.abs(stochastic) <= 1.0)


def test_predict_sets_the_evaluation_mode_only_where_a_module_is_not_in_it(monkeypatch):
    from torch import nn

    model = TOCLA("MlpPolicy", "MountainCarContinuous-v0", seed=0, recipe="streaming")
    obs = np.array([[-0.5, 0.01]], dtype=np.float32)
    model.predict(obs, deterministic=True)
    assert not any(module.training for module in model.policy.modules())
    calls = []
    train = nn.Module.train
    monkeypatch.setattr(nn.Module, "train", lambda module, mode=True: calls.append(mode) or train(module, mode))
    model.predict(obs, deterministic=True)
    assert calls == []  # every module in evaluation mode already: nothing walked
    model.policy.actor[0].train()  # a module a user put back in training mode
    calls.clear()
    model.predict(obs, deterministic=True)
    assert not model.policy.actor[0].training and calls and not any(calls)
    model.policy.set_training_mode(True)
    assert all(module.training for module in model.policy.modules())


def test_observation_scaling():
    import torch as th

    model = TOCLA("MlpPolicy", "MountainCarContinuous-v0", seed=0)
    low, high = model.observation_space.low, model.observation_space.high
    scaled = model.policy.scale_observation(th.as_tensor(np.stack([low, high, (low + high) / 2])))
    np.testing.assert_allclose(scaled.numpy(), [[-1, -1], [1, 1], [0, 0]], atol=1e-6)
    raw = TOCLA("MlpPolicy", "MountainCarContinuous-v0", normalize_observations=False)
    np.testing.assert_allclose(raw.policy.scale_observation(th.as_tensor(low[None])).numpy(), low[None])


class Bounded(MoveToTarget):
    """MoveToTarget with an observation box of +-3.4e38 (a stand-in for unbounded) on a second dimension."""

    def __init__(self):
        super().__init__()
        big = np.finfo(np.float32).max
        self.observation_space = spaces.Box(np.array([-1.0, -big], np.float32), np.array([1.0, big], np.float32))

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed)
        return np.array([obs[0], 3.0 * obs[0]], dtype=np.float32), info

    def step(self, action):
        obs, *rest = super().step(action)
        return (np.array([obs[0], 3.0 * obs[0]], dtype=np.float32), *rest)


def test_huge_finite_bounds_are_not_scaled(capsys):
    import torch as th

    model = TOCLA("MlpPolicy", Bounded(), seed=0, verbose=1, policy_kwargs=SMALL_NET)
    assert "observation dimensions [1] are not scaled" in capsys.readouterr().out
    assert model.policy.unscaled_dimensions == [1]
    # the first dimension is scaled by its bounds, the second one passes as it is
    features = model.policy.scale_observation(th.tensor([[0.5, 7.0]])).numpy()
    np.testing.assert_allclose(features, [[0.5, 7.0]])
    # so the second dimension reaches the networks: V differs where only it differs
    values = model.policy.predict_values(th.tensor([[0.0, 1.0], [0.0, 2.0]]))
    assert not th.isclose(values[0], values[1])
    TOCLA("MlpPolicy", "MountainCarContinuous-v0", verbose=1)
    assert "not scaled" not in capsys.readouterr().out


def test_observation_scaling_rule():
    big = np.finfo(np.float32).max
    low = np.array([-1.0, -np.inf, -big, 0.0, -1e6, -2e6, 3.0])
    high = np.array([1.0, np.inf, big, 255.0, 1e6, 2e6, 3.0])
    scale, offset, scaled = observation_scaling(low, high)
    assert scaled.tolist() == [True, False, False, True, True, False, False]
    np.testing.assert_allclose(low[scaled] * scale[scaled] + offset[scaled], -1.0)
    np.testing.assert_allclose(high[scaled] * scale[scaled] + offset[scaled], 1.0)
    assert np.all(scale[~scaled] == 1.0) and np.all(offset[~scaled] == 0.0)


@pytest.mark.parametrize("algo,learns_from", [(AC, "sampled"), (FAC, "sampled"), (CACLA, "executed"), (TOCLA, "executed")])
def test_actor_learns_from_the_right_action(algo, learns_from, monkeypatch):
    # a narrow action box and sigma 1: most sampled actions fall outside it and are clipped
    model = algo("MlpPolicy", Narrow(), seed=0, policy_kwargs=SMALL_NET)
    learned, executed = [], []
    update = model._update_actor

    def recording_update(obs, actions, advantages, stds, rows):
        learned.append(actions.copy())
        return update(obs, actions, advantages, stds, rows)

    class RecordExecuted(BaseCallback):
        def _on_step(self) -> bool:
            executed.append(self.locals["actions"].copy())
            return True

    monkeypatch.setattr(model, "_update_actor", recording_update)
    model.learn(200, callback=RecordExecuted())
    learned_actions = np.concatenate(learned).ravel()
    executed_actions = np.concatenate(executed).ravel()
    assert np.all(np.abs(executed_actions) <= 0.1)
    if learns_from == "executed":
        assert np.all(np.abs(learned_actions) <= 0.1)
    else:
        # the score of the sampled action: outside the box, and clipped it is what the env got
        assert np.mean(np.abs(learned_actions) > 0.1) > 0.5
    # (the first len(learned) executed actions are those of the states learned from, in order)
    np.testing.assert_array_equal(np.clip(learned_actions, -0.1, 0.1), executed_actions[: len(learned_actions)])


@pytest.mark.parametrize(
    "optimizer_kwargs,foreach,fused", [(dict(foreach=True), True, None), (dict(fused=False), None, False), ({}, None, True)]
)
def test_optimizer_kwargs_given_are_not_overridden(optimizer_kwargs, foreach, fused):
    # fused=True is the default only where the user left both fused and foreach unset
    model = TOCLA("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=dict(SMALL_NET, optimizer_kwargs=optimizer_kwargs))
    group = model.policy.actor_optimizer.param_groups[0]
    assert group["foreach"] == foreach and group["fused"] == fused and group["eps"] == 0.01
    model.learn(30)


class Narrow(MoveToTarget):
    """MoveToTarget with actions in [-0.1, 0.1]."""

    def __init__(self):
        super().__init__()
        self.action_space = spaces.Box(-0.1, 0.1, shape=(1,), dtype=np.float32)


def flushing():
    import torch as th

    return th.tensor([1e-39]).mul(1.0).item() == 0.0


@pytest.mark.parametrize("before", [False, True])
def test_learn_restores_the_denormal_mode(before):
    import torch as th

    from sb3_tocla.common.online import flush_denormals

    th.set_flush_denormal(before)
    try:
        with flush_denormals():
            assert flushing()
        assert flushing() == before
        model = TOCLA("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=SMALL_NET)
        model.learn(20)
        assert flushing() == before
    finally:
        th.set_flush_denormal(False)


@pytest.mark.parametrize("fast_updates", [True, False])
def test_learning_rate_schedules_reach_the_optimisers(fast_updates):
    # a schedule of the remaining progress: 1e-3 at the start, 1e-3 / 11 at the end
    def actor_schedule(progress: float) -> float:
        return 1e-3 / (1.0 + 10.0 * (1.0 - progress))

    model = TOCLA(
        "MlpPolicy",
        MoveToTarget(),
        actor_learning_rate=actor_schedule,
        critic_learning_rate=2e-3,
        seed=0,
        policy_kwargs=dict(SMALL_NET, fast_updates=fast_updates),
    )
    seen = []

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            seen.append(self.model.policy.actor_optimizer.param_groups[0]["lr"])
            return True

    model.learn(200, callback=Record())
    assert seen[0] == pytest.approx(1e-3, rel=1e-2) and seen[-1] == pytest.approx(1e-3 / 11, rel=0.05)
    assert all(a >= b for a, b in itertools.pairwise(seen))
    assert model.policy.critic_optimizer.param_groups[0]["lr"] == 2e-3
