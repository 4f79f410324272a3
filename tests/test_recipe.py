"""The streaming recipe, piece by piece: each option changes what it should and nothing else."""

import copy
import math

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import ALGOS, SMALL_NET, MoveToTarget
from gymnasium import spaces
from sb3_contrib.common.wrappers import TimeFeatureWrapper
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
from torch import nn

from sb3_tocla import AC, CACLA, FAC, TOCLA, ObGD, StreamAC
from sb3_tocla.common import online
from sb3_tocla.common.learner_choice import make_learner
from sb3_tocla.common.learners import AutogradLearner, ObGDLearner
from sb3_tocla.common.normalization import ReturnScaler, RunningMoments
from sb3_tocla.common.policies import OnlineActorCriticPolicy
from sb3_tocla.common.recipes import STREAMING_SETTINGS, recipe_policy_kwargs
from sb3_tocla.common.step_bounds import obgd_step_size

PAPER_ALGOS = ALGOS
ALL_ALGOS = [*ALGOS, StreamAC]


def recipe_kwargs(algo):
    return {} if algo is StreamAC else {"recipe": "streaming"}


def move_env(n_envs=1, seed=0, max_steps=10):
    return make_vec_env(MoveToTarget, n_envs=n_envs, env_kwargs=dict(max_steps=max_steps), seed=seed)


def make_policy(obs_dim=5, act_dim=3, low=-1.0, high=1.0, **kwargs):
    from gymnasium import spaces

    return OnlineActorCriticPolicy(
        spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32),
        spaces.Box(low, high, (act_dim,), np.float32),
        lambda _: 1.0,
        lambda _: 1.0,
        **kwargs,
    )


# ---- the networks ------------------------------------------------------------------------------


def test_layer_norm_makes_each_hidden_layer_zero_mean_unit_variance():
    policy = make_policy(net_arch=[64, 32], layer_norm=True, activation_fn=nn.LeakyReLU)
    norms = [m for m in policy.actor if isinstance(m, nn.LayerNorm)]
    assert len(norms) == 2 and all(not m.elementwise_affine for m in norms)
    assert not any(isinstance(m, nn.LayerNorm) for m in make_policy(net_arch=[64, 32]).actor)
    x = th.randn(100, 5) * 50 + 7  # badly scaled inputs
    hidden = policy.actor[1](policy.actor[0](x))  # Linear -> LayerNorm
    assert th.allclose(hidden.mean(dim=1), th.zeros(100), atol=1e-5)
    assert th.allclose(hidden.var(dim=1, unbiased=False), th.ones(100), atol=1e-3)
    assert isinstance(policy.actor[2], nn.LeakyReLU)
    assert not list(norms[0].parameters())  # parameter-free: the optimiser's parameters are the Linears'


def test_sparse_initialisation_zeroes_ninety_percent_of_each_unit_inputs():
    th.manual_seed(0)
    policy = make_policy(obs_dim=40, net_arch=[50, 20], init_sparsity=0.9, learn_std=True)
    linears = [m for m in policy.modules() if isinstance(m, nn.Linear)]
    assert len(linears) == 7  # 3 actor, std head, 3 critic
    for layer in linears:
        fan_in = layer.weight.shape[1]
        zeros_per_row = (layer.weight == 0).sum(dim=1)
        assert th.all(zeros_per_row == int(0.9 * fan_in)), (fan_in, zeros_per_row)
        assert layer.weight.abs().max() <= 1.0 / math.sqrt(fan_in)
        assert th.all(layer.bias == 0)
    # where the zeros are differs between rows; the dense weights fill the bound
    first = linears[0].weight
    assert not th.equal(first[0] == 0, first[1] == 0)
    assert first.abs().max() > 0.8 / math.sqrt(40)
    dense = make_policy(obs_dim=40, net_arch=[50, 20])
    assert (dense.actor[0].weight == 0).float().mean() < 0.01


def test_learned_std_head_and_its_gradient():
    """sigma(S) = softplus(z) * half range, and the score step's gradient on z is that of -delta log N(A; mu, sigma)."""
    th.manual_seed(0)
    policy = make_policy(obs_dim=3, act_dim=2, low=-2.0, high=2.0, net_arch=[8], learn_std=True, optimizer_class=th.optim.SGD)
    obs = th.randn(1, 3)
    with th.no_grad():
        mean, std = policy.actor_distribution(obs)
        z = policy.actor_std(policy.actor[:-1](obs))
    assert th.allclose(std, nn.functional.softplus(z) * 2.0)
    action = (mean + th.tensor([[0.7, -1.9]]) * std).numpy()
    for group in policy.actor_optimizer.param_groups:
        group["lr"] = 0.0  # the step leaves the gradient in .grad and the weights as they are
    AutogradLearner(policy).score_step(obs.numpy(), action, np.array([1.5]), np.array([1.0]), 0.0, 1)
    # d/d sigma of -delta log N(a; mu, sigma) = -delta ((a - mu)^2 / sigma^3 - 1 / sigma); d sigma / dz = sigmoid(z) 2
    a = th.as_tensor(action)
    d_sigma = -1.5 * ((a - mean) ** 2 / std**3 - 1.0 / std)
    expected = (d_sigma * th.sigmoid(z) * 2.0)[0]
    assert th.allclose(policy.actor_std.bias.grad, expected, rtol=1e-4)
    assert policy.actor_std.bias.grad[0] > 0 > policy.actor_std.bias.grad[1]  # 0.7 sigma: narrower; 1.9 sigma: wider


def test_learned_std_explores_with_sigma_of_the_state():
    model = AC("MlpPolicy", move_env(), seed=0, policy_kwargs=dict(SMALL_NET, learn_std=True), actor_learning_rate=1e-3)
    model.learn(50)
    assert model._learner.stds is not None and model._learner.stds.shape[1] == 1
    obs = np.zeros((1000, 1), np.float32)
    actions = np.array([model.predict(o, deterministic=False)[0] for o in obs[:200]])
    std = model.policy.actor_distribution(th.zeros(1, 1))[1]
    # predict(deterministic=False) draws with the learned sigma (clipped to the box by predict)
    assert abs(np.std(actions) - min(std.item(), 1.0)) < 0.25 * std.item() + 0.05
    assert isinstance(model.logger.name_to_value, dict)


def test_unsquashed_mean_is_affine_and_clipped():
    policy = make_policy(obs_dim=2, act_dim=1, low=0.0, high=4.0, net_arch=[4], squash_mean=False)
    out = policy.actor(th.ones(1, 2))
    assert th.allclose(policy.actor_mean(th.ones(1, 2)), 0.0 + (out + 1.0) * 2.0)
    with th.no_grad():
        policy.actor[-1].bias.fill_(100.0)
    assert policy.actor_mean(th.ones(1, 2)).item() > 4.0  # the mean itself is not bounded
    assert policy._predict(th.ones(1, 2), deterministic=True).item() == 4.0  # the action is


# ---- ObGD --------------------------------------------------------------------------------------


def test_obgd_step_size_bound():
    assert obgd_step_size(1.0, 2.0, 0.5, 0.1) == 1.0  # M = 2 * 1 * 0.1 = 0.2 <= 1
    assert obgd_step_size(1.0, 2.0, 3.0, 0.5) == pytest.approx(1.0 / 3.0)  # M = 2 * 3 * 0.5 = 3
    assert obgd_step_size(0.5, 3.0, -4.0, 1.0) == pytest.approx(0.5 / 6.0)  # |delta| counts
    assert obgd_step_size(1.0, 2.0, 0.01, 0.75) == pytest.approx(1.0 / 1.5)  # delta_bar = max(|delta|, 1)


def test_obgd_step_on_a_constructed_gradient():
    w = nn.Parameter(th.tensor([1.0, -2.0, 0.5]))
    opt = ObGD([w], lr=1.0, kappa=2.0)
    w.grad = th.tensor([0.5, -1.0, 0.25])  # grad y, ||.||_1 = 1.75
    size = opt.step_toward(2.0)  # M = 1 * 2 * 2 * 1.75 = 7 > 1: s = 1/7
    assert size == pytest.approx(1.0 / 7.0)
    assert th.allclose(w.detach(), th.tensor([1.0, -2.0, 0.5]) + (2.0 / 7.0) * th.tensor([0.5, -1.0, 0.25]))
    # the bounded step does not overshoot: y = g . w changes by s delta ||g||^2 < delta
    g = th.tensor([0.5, -1.0, 0.25])
    assert (2.0 / 7.0) * g.square().sum() < 2.0
    with pytest.raises(RuntimeError, match="step_toward"):
        opt.step()


def test_obgd_traces_accumulate_and_reset():
    w = nn.Parameter(th.zeros(2))
    opt = ObGD([w], lr=0.1, kappa=1.0)
    for _ in range(3):
        w.grad = th.tensor([1.0, 0.0])
        opt.step_toward(0.0, trace_decay=0.5)  # no error: no move, but the trace accumulates
    trace = opt.state[w]["trace"]
    assert th.allclose(trace, th.tensor([1.75, 0.0]))
    assert th.equal(w.detach(), th.zeros(2))
    assert "trace" in opt.state_dict()["state"][0]  # saved with the optimiser
    opt.reset_traces()
    assert th.equal(opt.state[w]["trace"], th.zeros(2))


@pytest.mark.parametrize("kwargs", [dict(lr=-0.1), dict(lr=float("inf")), dict(lr=True), dict(kappa=-1.0), dict(kappa="2")])
def test_obgd_refuses_bad_values(kwargs):
    name = next(iter(kwargs))
    with pytest.raises(ValueError, match=name):
        ObGD([nn.Parameter(th.zeros(1))], **kwargs)


def test_obgd_forward_view_critic_step_does_not_overshoot():
    """One critic step toward a far target moves V(S) toward it, and not past it."""
    th.manual_seed(0)
    policy = make_policy(obs_dim=4, act_dim=1, net_arch=[16], optimizer_class=ObGD, normalize_observations="none")
    learner = ObGDLearner(policy)
    obs = np.ones((1, 4), np.float32)
    for target in (100.0, -50.0, 3.0):
        before = learner.values(obs)[0][0]
        learner.critic_step(obs, np.array([target]))
        after = learner.values(obs)[0][0]
        assert (after - before) * (target - before) > 0  # toward
        assert abs(after - before) <= abs(target - before)  # not past


def test_obgd_cacla_step_moves_the_mean_toward_the_action_without_overshooting():
    th.manual_seed(1)
    policy = make_policy(obs_dim=3, act_dim=2, net_arch=[16], optimizer_class=ObGD, squash_mean=False)
    learner = ObGDLearner(policy)
    obs = np.ones((1, 3), np.float32)
    target = np.array([[0.9, -0.8]], np.float32)
    before = learner.means(obs)[0]
    learner.actor_step(obs, target, np.ones(1), 1)
    after = learner.means(obs)[0]
    assert np.linalg.norm(after - target) < np.linalg.norm(before - target)
    assert np.dot((after - before)[0], (target - before)[0]) <= np.dot((target - before)[0], (target - before)[0])


def test_make_learner_chooses_obgd_and_refuses_mixed_or_trace_without_obgd():
    from sb3_tocla.common.compiled_obgd import CompiledObGDLearner

    policy = make_policy(optimizer_class=ObGD)
    learner, reason = make_learner(policy)
    assert type(learner) is CompiledObGDLearner and reason is None
    learner, reason = make_learner(make_policy(optimizer_class=ObGD, fast_updates=False))
    assert type(learner) is ObGDLearner and reason == "fast_updates is False"
    policy.critic_optimizer = th.optim.Adam(policy.critic.parameters())
    with pytest.raises(ValueError, match="ObGD must be the optimiser of both"):
        make_learner(policy)
    with pytest.raises(ValueError, match="traces need ObGD"):
        make_learner(make_policy(), trace_decay=0.5)


# ---- normalisation ----------------------------------------------------------------------------


class NoisyStream(gym.Env):
    """Observations and rewards drawn from the env's generator whatever the action; truncated after 7 steps."""

    def __init__(self):
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def _obs(self):
        return (self.np_random.normal(0.0, 1.0, 2) * [2.0, 30.0] + [3.0, -40.0]).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        return self._obs(), float(self.np_random.normal(-1.0, 5.0)), False, self.t >= 7, {}


def test_running_statistics_equal_vecnormalize_step_by_step():
    """The model's own observation and return statistics are VecNormalize's, to the bit, at every step."""
    gamma = 0.95
    model = TOCLA(
        "MlpPolicy",
        make_vec_env(NoisyStream, n_envs=2, seed=3),
        gamma=gamma,
        normalize_observations="running",
        scale_rewards=True,
        seed=0,
        policy_kwargs=SMALL_NET,
    )
    venv = VecNormalize(make_vec_env(NoisyStream, n_envs=2, seed=3), gamma=gamma)
    venv.seed(0)  # as the model seeds its env
    venv.reset()
    seen = []
    model.learn(2)
    model.num_timesteps = 0
    for estimator_index, estimator in enumerate(model._return_estimators):
        step = estimator.step

        def record(reward, next_value, terminated, truncated, step=step, i=estimator_index):
            seen.append((i, reward))
            return step(reward, next_value, terminated, truncated)

        estimator.step = record
    venv.step(np.zeros((2, 1), np.float32))  # the model's first step, taken before the recording
    for _ in range(40):
        model.learn(2, reset_num_timesteps=False)
        _, rewards, _, _ = venv.step(np.zeros((2, 1), np.float32))
        np.testing.assert_array_equal(model.policy.obs_mean.numpy(), venv.obs_rms.mean)
        np.testing.assert_array_equal(model.policy.obs_var.numpy(), venv.obs_rms.var)
        assert model.policy.obs_count.item() == venv.obs_rms.count
        assert model._reward_scaler.moments.var == venv.ret_rms.var
        np.testing.assert_array_equal([r for _, r in seen[-2:]], rewards)
    # and the network input is VecNormalize's output
    obs = venv.get_original_obs()
    np.testing.assert_array_equal(
        model.policy.scale_observation(th.as_tensor(obs)).numpy(), venv.normalize_obs(obs).astype(np.float32)
    )


@pytest.mark.parametrize("n_envs", [1, 2])  # one env: the compiled kernels
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_return_scaler_and_moments_equal_vecnormalize_arithmetic(n_envs, dtype):
    rng = np.random.default_rng(0)
    gamma = 0.9
    venv = VecNormalize(DummyVecEnv([MoveToTarget] * n_envs), gamma=gamma)
    moments, returns = RunningMoments((1,)), ReturnScaler(n_envs, gamma)
    for _ in range(200):
        obs = rng.normal(3.0, 2.0, (n_envs, 1)).astype(dtype)
        rewards = rng.normal(-1.0, 5.0, n_envs).astype(np.float32)
        dones = rng.random(n_envs) < 0.1
        venv.obs_rms.update(obs)
        moments.update(obs)
        venv.returns = venv.returns * gamma + rewards
        venv.ret_rms.update(venv.returns)
        expected_reward = venv.normalize_reward(rewards)
        venv.returns[dones] = 0
        np.testing.assert_array_equal(returns.scale(rewards, dones), expected_reward)
        np.testing.assert_array_equal(moments.mean, venv.obs_rms.mean)
        np.testing.assert_array_equal(moments.var, venv.obs_rms.var)
        np.testing.assert_array_equal(moments.normalize(obs).astype(np.float32), venv.normalize_obs(obs))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_moments_of_single_samples_equal_running_mean_std(dtype):
    # the compiled merge of one sample, on several dimensions, against SB3's RunningMeanStd
    rng = np.random.default_rng(1)
    expected, moments = RunningMeanStd(shape=(5,)), RunningMoments((5,))
    for _ in range(300):
        batch = (rng.normal(0.0, 1.0, (1, 5)) * [1e-3, 1.0, 10.0, 1e3, 1e5] + 7.0).astype(dtype)
        expected.update(batch)
        moments.update(batch)
        np.testing.assert_array_equal(moments.mean, expected.mean)
        np.testing.assert_array_equal(moments.var, expected.var)
        assert float(moments.count) == expected.count


def patch_learner(monkeypatch, wrap):
    """Make every learner that learn() creates pass through ``wrap`` first."""
    make = online.make_learner

    def making(*args, **kwargs):
        learner, reason = make(*args, **kwargs)
        wrap(learner)
        return learner, reason

    monkeypatch.setattr(online, "make_learner", making)


def test_normalised_bootstrap_at_truncation_under_vecnormalize(monkeypatch):
    """Under VecNormalize the critic bootstraps from the normalised terminal observation, not the raw one."""
    from test_identity import JumpAtTimeLimit

    venv = VecNormalize(DummyVecEnv([lambda: JumpAtTimeLimit(max_steps=4)]), norm_obs=True, norm_reward=False)
    model = TOCLA("MlpPolicy", venv, bootstrap_time_limits=True, normalize_observations=False, seed=0)
    seen = []

    def wrap(learner):
        values = learner.values

        def recording(obs):
            seen.append((obs.copy(), venv.obs_rms.mean.copy(), venv.obs_rms.var.copy()))
            return values(obs)

        learner.values = recording

    patch_learner(monkeypatch, wrap)
    model.learn(8)
    # steps 4 and 8 end an episode at the time limit: S' (the first row) is the terminal observation
    ends = [seen[i] for i in (3, 7)]
    for obs, mean, var in ends:
        raw_terminal = np.array([1.0])
        expected = np.clip((raw_terminal - mean) / np.sqrt(var + 1e-8), -10, 10)
        np.testing.assert_allclose(obs[0], expected, rtol=1e-6)
        assert abs(obs[0, 0] - 1.0) > 1e-3


@pytest.mark.parametrize("what", ["observations", "rewards"])
def test_refuses_to_normalise_twice_under_vecnormalize(what):
    venv = VecNormalize(move_env(), norm_obs=what == "observations", norm_reward=what == "rewards")
    kwargs = dict(normalize_observations="running") if what == "observations" else dict(scale_rewards=True)
    model = TOCLA("MlpPolicy", venv, seed=0, **kwargs)
    with pytest.raises(ValueError, match="VecNormalize"):
        model.learn(10)


def test_recipe_on_vecnormalize_with_its_own_statistics_off():
    """The Zoo's way (normalize: true) works when the model's own normalisation is off."""
    venv = VecNormalize(move_env(), gamma=0.99)
    model = TOCLA("MlpPolicy", venv, recipe="streaming", normalize_observations=False, scale_rewards=False, seed=0)
    model.learn(200)
    assert model.num_timesteps == 200


# ---- save, load, continue -----------------------------------------------------------------------


def params(model):
    return th.cat([p.detach().flatten() for p in model.policy.parameters()])


@pytest.mark.parametrize("algo", ALL_ALGOS, ids=lambda a: a.__name__)
def test_recipe_save_load_continues_identically(algo, tmp_path):
    model = algo("MlpPolicy", move_env(seed=11), seed=0, **recipe_kwargs(algo))
    model.learn(120)
    model.save(tmp_path / "model.zip")
    loaded = algo.load(tmp_path / "model.zip", env=move_env(seed=11))
    assert loaded.policy.observation_normalization == "running"
    assert th.equal(loaded.policy.obs_mean, model.policy.obs_mean) and loaded.policy.obs_count > 100
    assert loaded._reward_scaler.moments.var == model._reward_scaler.moments.var
    model.set_env(move_env(seed=11))
    model.get_env().seed(model.seed)
    model.learn(150, reset_num_timesteps=False)
    loaded.learn(150, reset_num_timesteps=False)
    assert th.equal(params(model), params(loaded))
    assert th.equal(model.policy.obs_var, loaded.policy.obs_var)
    if algo is StreamAC:
        traces = [s["trace"] for s in model.policy.critic_optimizer.state.values()]
        assert traces and all(th.isfinite(t).all() for t in traces)


def test_vecnormalize_save_load_continues_identically(tmp_path):
    """The Zoo's way: the model and VecNormalize's statistics saved apart, loaded together, continue identically."""
    venv = VecNormalize(move_env(seed=4), gamma=0.99)
    model = TOCLA("MlpPolicy", venv, recipe="streaming", normalize_observations=False, scale_rewards=False, seed=0)
    model.learn(100)
    model.save(tmp_path / "model.zip")
    venv.save(tmp_path / "vecnormalize.pkl")

    loaded = TOCLA.load(tmp_path / "model.zip", env=VecNormalize.load(tmp_path / "vecnormalize.pkl", move_env(seed=4)))
    model.set_env(VecNormalize.load(tmp_path / "vecnormalize.pkl", move_env(seed=4)))
    model.get_env().seed(model.seed)
    model.learn(150, reset_num_timesteps=False)
    loaded.learn(150, reset_num_timesteps=False)
    assert th.equal(params(model), params(loaded))
    np.testing.assert_array_equal(model.get_env().obs_rms.mean, loaded.get_env().obs_rms.mean)


def test_statistics_are_frozen_outside_learn():
    model = TOCLA("MlpPolicy", move_env(), recipe="streaming", seed=0)
    model.learn(50)
    mean = model.policy.obs_mean.clone()
    for _ in range(20):
        model.predict(np.array([0.7], np.float32))
    assert th.equal(model.policy.obs_mean, mean)


# ---- exploration --------------------------------------------------------------------------------


def test_exploration_decays_per_step():
    model = CACLA(
        "MlpPolicy", move_env(), seed=0, exploration_decay_per="step", exploration_decay=0.99, policy_kwargs=SMALL_NET
    )
    model.learn(25)  # 2 episodes and a half
    assert model.exploration_stds[0] == pytest.approx(max(0.1, 0.99**25))
    per_episode = CACLA("MlpPolicy", move_env(), seed=0, exploration_decay=0.99, policy_kwargs=SMALL_NET)
    per_episode.learn(25)
    assert per_episode.exploration_stds[0] == pytest.approx(0.99**2)


# ---- the recipe as one argument -------------------------------------------------------------------


@pytest.mark.parametrize("algo", PAPER_ALGOS, ids=lambda a: a.__name__)
def test_recipe_sets_every_piece(algo):
    model = algo("MlpPolicy", move_env(), recipe="streaming", seed=0)
    policy = model.policy
    assert policy.net_arch == dict(pi=[128, 128], vf=[128, 128]) and policy.layer_norm
    assert policy.activation_fn is nn.LeakyReLU and policy.init_sparsity == 0.9
    assert isinstance(policy.actor_optimizer, ObGD) and isinstance(policy.critic_optimizer, ObGD)
    assert policy.actor_optimizer.defaults["kappa"] == 3.0 and policy.critic_optimizer.defaults["kappa"] == 2.0
    assert policy.observation_normalization == "running" and model.scale_rewards and not policy.squash_mean
    assert policy.learn_std == (algo in (AC, FAC))
    assert model.actor_learning_rate == model.critic_learning_rate == 1.0
    if algo in (FAC, TOCLA):
        assert model.td_lambda == STREAMING_SETTINGS["td_lambda"]


@pytest.mark.parametrize("algo", PAPER_ALGOS, ids=lambda a: a.__name__)
def test_without_recipe_nothing_changes(algo):
    model = algo("MlpPolicy", move_env(), seed=0)
    policy = model.policy
    assert model.recipe is None and policy.net_arch == dict(pi=[400, 300], vf=[400, 300])
    assert not policy.layer_norm and policy.init_sparsity is None and not policy.learn_std and policy.squash_mean
    assert type(policy.actor_optimizer) is th.optim.Adam and policy.observation_normalization == "bounds"
    assert model.exploration_decay_per == "episode" and not model.scale_rewards and model._trace_decay == 0.0


def test_given_values_win_over_the_recipe():
    model = TOCLA(
        "MlpPolicy",
        move_env(),
        recipe="streaming",
        td_lambda=0.3,
        actor_learning_rate=0.5,
        scale_rewards=False,
        policy_kwargs=dict(net_arch=[16], layer_norm=False),
        seed=0,
    )
    assert model.td_lambda == 0.3 and model.actor_learning_rate == 0.5 and not model.scale_rewards
    assert model.policy.net_arch == dict(pi=[16], vf=[16]) and not model.policy.layer_norm
    assert model.policy.init_sparsity == 0.9 and model.critic_learning_rate == 1.0  # the rest is the recipe's


def test_recipe_policy_kwargs_leave_the_users_dict_alone():
    user = dict(net_arch=[8])
    merged = recipe_policy_kwargs("streaming", True, user)
    assert user == dict(net_arch=[8]) and merged["net_arch"] == [8] and merged["learn_std"] is True
    assert recipe_policy_kwargs(None, True, user) is user


@pytest.mark.parametrize("algo", ALL_ALGOS, ids=lambda a: a.__name__)
def test_recipe_learns_move_to_target(algo):
    """
    Doing nothing scores about -5 and the best policy about -0.6. With a one-dimensional observation
    layer normalisation makes the networks nearly piecewise constant in x (LN(w x + b) depends on x
    through the direction of w x + b only), so the recipe learns the bang-bang policy (about -1.5)
    here, not the fine one: > -2 and 2 better than untrained needs learning.
    """
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    model = algo("MlpPolicy", move_env(seed=1), seed=1, policy_kwargs=dict(net_arch=[32, 32]), **recipe_kwargs(algo))
    before, _ = evaluate_policy(model, Monitor(MoveToTarget()), n_eval_episodes=30, deterministic=True)
    model.learn(3000)
    after, _ = evaluate_policy(model, Monitor(MoveToTarget()), n_eval_episodes=30, deterministic=True)
    assert after > -2.0 and after > before + 2.0, f"{algo.__name__} return {after:.2f} (before {before:.2f})"


def test_recipe_with_the_time_feature_wrapper():
    env = make_vec_env(MoveToTarget, n_envs=1, seed=0, wrapper_class=TimeFeatureWrapper, env_kwargs=dict(max_steps=10))
    model = StreamAC("MlpPolicy", env, seed=0)
    assert model.observation_space.shape == (2,)
    model.learn(300)
    assert model.num_timesteps == 300


# ---- StreamAC ----------------------------------------------------------------------------------


def test_stream_ac_traces_reset_at_episode_ends(monkeypatch):
    model = StreamAC("MlpPolicy", move_env(max_steps=5), seed=0, policy_kwargs=dict(net_arch=[8, 8]))
    ended = []

    def wrap(learner):
        reset = learner.episode_ended

        def recording():
            ended.append(model.num_timesteps)
            reset()
            for opt in (model.policy.actor_optimizer, model.policy.critic_optimizer):
                assert all(th.count_nonzero(s["trace"]) == 0 for s in opt.state.values())

        learner.episode_ended = recording

    patch_learner(monkeypatch, wrap)
    model.learn(14)
    assert ended == [0, 5, 10]  # at the start of learn(), then at each episode's end
    # mid-episode, the traces hold the decayed sum of gradients
    assert any(th.count_nonzero(s["trace"]) > 0 for s in model.policy.critic_optimizer.state.values())
    assert model._trace_decay == pytest.approx(0.99 * 0.8)


def test_stream_ac_learns_move_to_target_with_one_seed_after_another():
    """StreamAC on its own: three seeds, each clearly better than untrained after 2500 steps."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    for seed in (0, 2, 3):
        model = StreamAC("MlpPolicy", move_env(seed=seed), seed=seed, policy_kwargs=dict(net_arch=[32, 32]))
        before, _ = evaluate_policy(model, Monitor(MoveToTarget()), n_eval_episodes=30, deterministic=True)
        model.learn(2500)
        after, _ = evaluate_policy(model, Monitor(MoveToTarget()), n_eval_episodes=30, deterministic=True)
        assert after > -2.0 and after > before + 1.5, (seed, before, after)


def test_stream_ac_takes_one_env():
    with pytest.raises(ValueError, match="one env"):
        StreamAC("MlpPolicy", move_env(n_envs=2))


def test_obgd_learner_critic_is_td_lambda_backward_view():
    """A linear critic, three steps by hand: e <- c e + grad V, theta <- theta + s delta e with ObGD's s."""
    th.manual_seed(0)
    policy = make_policy(obs_dim=2, act_dim=1, net_arch=[], optimizer_class=ObGD, normalize_observations="none")
    policy.critic_optimizer = ObGD(policy.critic.parameters(), lr=0.1, kappa=2.0)
    learner = ObGDLearner(policy, trace_decay=0.5)
    layer = policy.critic[0]
    theta = np.concatenate([layer.weight.detach().numpy().ravel(), layer.bias.detach().numpy()]).astype(np.float64)
    trace = np.zeros(3)
    for x, target in (([1.0, 2.0], 3.0), ([-1.0, 0.5], -2.0), ([0.2, 0.2], 10.0)):
        features = np.array([*x, 1.0])
        delta = target - features @ theta
        trace = 0.5 * trace + features
        bound = 0.1 * 2.0 * max(abs(delta), 1.0) * np.abs(trace).sum()
        theta = theta + (0.1 / bound if bound > 1 else 0.1) * delta * trace
        learner.critic_step(np.array([x], np.float32), np.array([target]))
        ours = np.concatenate([layer.weight.detach().numpy().ravel(), layer.bias.detach().numpy()])
        np.testing.assert_allclose(ours, theta, rtol=1e-5)
    learner.episode_ended()
    assert all(th.count_nonzero(s["trace"]) == 0 for s in policy.critic_optimizer.state.values())


# ---- bad values -----------------------------------------------------------------------------------

BAD_ALGORITHM_ARGUMENTS = [
    ("recipe", "fast"),
    ("recipe", True),
    ("normalize_observations", "yes"),
    ("normalize_observations", 1.5),
    ("scale_rewards", "no"),
    ("scale_rewards", 1),
    ("exploration_decay_per", "epoch"),
    ("exploration_decay_per", 1),
]


@pytest.mark.parametrize(("name", "value"), BAD_ALGORITHM_ARGUMENTS)
def test_bad_algorithm_arguments_are_refused_by_name(name, value):
    with pytest.raises(ValueError, match=name):
        TOCLA("MlpPolicy", move_env(), **{name: value})


@pytest.mark.parametrize("value", [-0.1, float("inf"), float("nan"), True, "0.01"])
@pytest.mark.parametrize("algo", [AC, FAC, StreamAC], ids=lambda a: a.__name__)
def test_bad_entropy_coef_is_refused(algo, value):
    with pytest.raises(ValueError, match="entropy_coef"):
        algo("MlpPolicy", move_env(), entropy_coef=value)


@pytest.mark.parametrize("value", [-0.1, 1.5, True, "0.8"])
def test_bad_stream_ac_lambda_is_refused(value):
    with pytest.raises(ValueError, match="td_lambda"):
        StreamAC("MlpPolicy", move_env(), td_lambda=value)


BAD_POLICY_ARGUMENTS = [
    ("layer_norm", 1),
    ("layer_norm", "true"),
    ("learn_std", None),
    ("squash_mean", 0),
    ("init_sparsity", 1.0),
    ("init_sparsity", -0.1),
    ("init_sparsity", True),
    ("init_sparsity", "0.9"),
    ("critic_optimizer_kwargs", [1]),
]


@pytest.mark.parametrize("algo", [CACLA, TOCLA], ids=lambda a: a.__name__)
def test_learned_std_is_refused_for_the_cacla_rule(algo):
    with pytest.raises(ValueError, match="learn_std"):
        algo("MlpPolicy", move_env(), policy_kwargs=dict(learn_std=True))


@pytest.mark.parametrize(("name", "value"), BAD_POLICY_ARGUMENTS)
def test_bad_policy_arguments_are_refused_by_name(name, value):
    with pytest.raises(ValueError, match=name):
        TOCLA("MlpPolicy", move_env(), policy_kwargs={name: value})


def test_observation_statistics_update_the_tensors_of_a_copied_policy():
    # the policy keeps numpy views of its statistics' tensors: a copy must update its own tensors
    model = TOCLA("MlpPolicy", "Pendulum-v1", recipe="streaming", seed=0, policy_kwargs=SMALL_NET)
    model.learn(20)
    copied = copy.deepcopy(model.policy)
    count = model.policy.obs_count.item()
    copied.update_observation_statistics(np.full((1, 3), 5.0))
    assert copied.obs_count.item() == count + 1
    assert model.policy.obs_count.item() == count
    model.policy.update_observation_statistics(np.full((1, 3), 5.0))
    np.testing.assert_array_equal(copied.obs_mean.numpy(), model.policy.obs_mean.numpy())


@pytest.mark.parametrize("recipe", [None, "streaming"])
def test_learner_that_reuses_no_pass_is_asked_for_the_current_states_only(monkeypatch, recipe):
    # TOCLA's oldest waiting state rides along in the forward passes only for a learner that reuses them
    sizes = []

    def wrap(learner):
        for name in ("means", "values"):
            method = getattr(learner, name)

            def recorded(obs, _method=method):
                sizes.append(len(obs))
                return _method(obs)

            setattr(learner, name, recorded)

    patch_learner(monkeypatch, wrap)
    model = TOCLA("MlpPolicy", "Pendulum-v1", recipe=recipe, seed=0, policy_kwargs=SMALL_NET)
    model.use_fused_step = False  # the Python loop (the compiled step calls the kernels itself)
    model.learn(50)
    assert type(model._learner).__name__ == ("CompiledObGDLearner" if recipe else "CompiledLearner")
    assert set(sizes) == ({1} if recipe else {1, 2})
