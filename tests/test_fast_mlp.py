"""The compiled updates against a plain autograd + ``torch.optim.Adam`` reference.

Tolerances: the kernels do the same float32 operations as autograd and Adam, but they sum the dot
products in another order (vectorised), so each step differs by a few float32 roundings (about
1e-7 relative). Adam turns a gradient difference into a parameter difference of at most about
lr x (relative difference) per step, so after a few hundred steps the parameters may differ by
~1e-6 (absolute, for weights of size ~0.1). The tests allow 2e-5; a wrong gradient (a missing
factor, a wrong row, a stale forward pass) moves the parameters by lr ~1e-3 per step and fails.
"""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import ALGOS, MoveToTarget
from stable_baselines3.common.env_util import make_vec_env
from torch import nn

from sb3_tocla import TOCLA
from sb3_tocla.common.fast_mlp import FastMLP, unsupported_reason
from sb3_tocla.common.learners import AutogradLearner, CompiledLearner
from sb3_tocla.common.online import flush_denormals
from sb3_tocla.common.policies import _mlp

ATOL = 2e-5


def _net(in_dim: int, hidden: list[int], out_dim: int, activation: type[nn.Module], seed: int) -> nn.Sequential:
    th.manual_seed(seed)
    net = _mlp(in_dim, hidden, out_dim, activation)
    for module in net.modules():
        if isinstance(module, nn.Linear):
            nn.init.xavier_uniform_(module.weight)
            nn.init.uniform_(module.bias, -0.1, 0.1)
    return net


def _assert_same_parameters(reference: nn.Module, fast: nn.Module, atol: float = ATOL) -> None:
    for (name, a), (_, b) in zip(reference.named_parameters(), fast.named_parameters(), strict=True):
        np.testing.assert_allclose(b.detach().numpy(), a.detach().numpy(), rtol=0, atol=atol, err_msg=name)


@pytest.mark.parametrize("activation", [nn.ReLU, nn.Tanh])
def test_value_step_matches_autograd_and_adam(activation):
    reference = _net(3, [64, 48], 1, activation, seed=0)
    fast = copy.deepcopy(reference)
    reference_optimizer = th.optim.Adam(reference.parameters(), lr=1e-3, eps=0.01)
    kernel = FastMLP(fast, th.optim.Adam(fast.parameters(), lr=1e-3, eps=0.01))
    rng = np.random.default_rng(0)
    with flush_denormals():
        for step in range(300):
            batch = 1 if step % 3 else 4
            x = rng.uniform(-1, 1, (batch, 3)).astype(np.float32)
            targets = rng.normal(size=batch)
            values = reference(th.as_tensor(x)).squeeze(-1)
            loss = 0.5 * (th.as_tensor(targets, dtype=th.float32) - values).square().mean()
            reference_optimizer.zero_grad()
            loss.backward()
            reference_optimizer.step()
            fast_values = kernel.train_value(x, targets)
            np.testing.assert_allclose(fast_values, values.detach().numpy(), rtol=0, atol=ATOL)
    _assert_same_parameters(reference, fast)
    # the moments are torch's own state, in torch's format
    state = kernel.optimizer.state[fast[0].weight]
    reference_state = reference_optimizer.state[reference[0].weight]
    assert float(state["step"]) == float(reference_state["step"]) == 300
    np.testing.assert_allclose(state["exp_avg_sq"].numpy(), reference_state["exp_avg_sq"].numpy(), rtol=1e-3, atol=1e-9)


def test_mean_step_matches_autograd_and_adam():
    low = np.array([-1.0, 0.0], dtype=np.float32)
    half_range = np.array([1.0, 2.0], dtype=np.float32)
    reference = _net(2, [40, 30], 2, nn.ReLU, seed=1)
    fast = copy.deepcopy(reference)
    reference_optimizer = th.optim.Adam(reference.parameters(), lr=2e-3, eps=0.01)
    # inputs scaled by the kernel as the policy scales observations
    scale, offset = np.array([2.0, 0.5], dtype=np.float32), np.array([-1.0, 0.25], dtype=np.float32)
    kernel = FastMLP(
        fast,
        th.optim.Adam(fast.parameters(), lr=2e-3, eps=0.01),
        input_scale=scale,
        input_offset=offset,
        output="tanh_box",
        low=low,
        half_range=half_range,
    )
    rng = np.random.default_rng(1)
    with flush_denormals():
        for step in range(300):
            batch = 1 if step % 2 else 3
            x = rng.uniform(-1, 1, (batch, 2)).astype(np.float32)
            actions = rng.uniform(low, low + 2 * half_range, (batch, 2)).astype(np.float32)
            weights = rng.uniform(0.1, 2.0, batch)
            denominator = batch + step % 2
            features = th.as_tensor(x) * th.as_tensor(scale) + th.as_tensor(offset)
            mean = th.as_tensor(low) + (th.tanh(reference(features)) + 1.0) * th.as_tensor(half_range)
            loss = (th.as_tensor(weights, dtype=th.float32) * 0.5 * (mean - th.as_tensor(actions)).square().sum(1)).sum()
            loss = loss / denominator
            reference_optimizer.zero_grad()
            loss.backward()
            reference_optimizer.step()
            fast_loss = kernel.train_mean(x, actions, weights, denominator)
            assert fast_loss == pytest.approx(loss.item(), rel=1e-4, abs=1e-7)
    _assert_same_parameters(reference, fast)
    with th.no_grad():
        features = th.as_tensor(x) * th.as_tensor(scale) + th.as_tensor(offset)
        mean = th.as_tensor(low) + (th.tanh(reference(features)) + 1.0) * th.as_tensor(half_range)
    np.testing.assert_allclose(kernel.forward(x), mean.numpy(), rtol=0, atol=ATOL)


def test_kept_forward_pass_is_reused_once():
    net = _net(2, [16], 1, nn.ReLU, seed=2)
    kernel = FastMLP(net, th.optim.Adam(net.parameters(), lr=1e-2))
    x = np.array([[0.1, 0.2], [0.5, -0.5]], dtype=np.float32)
    before = kernel.forward(x, keep=True)
    # rows=[1]: the kept pass's second row; its value is the one of the forward pass
    assert kernel.train_value(x[1:], np.array([3.0]), rows=np.array([1]))[0] == before[1, 0]
    # the step dropped the kept pass: the next step with rows computes a new forward pass
    after = kernel.forward(x[1:])[0, 0]
    assert after != before[1, 0]
    assert kernel.finite
    assert kernel.train_value(x[1:], np.array([3.0]), rows=np.array([0]))[0] == after


def test_rebinds_after_the_optimizer_state_is_replaced():
    net = _net(2, [16], 1, nn.ReLU, seed=3)
    optimizer = th.optim.Adam(net.parameters(), lr=1e-2)
    kernel = FastMLP(net, optimizer)
    x, target = np.array([[0.3, 0.3]], dtype=np.float32), np.array([1.0])
    kernel.train_value(x, target)
    saved = copy.deepcopy(optimizer.state_dict())
    kernel.train_value(x, target)
    optimizer.load_state_dict(saved)  # new state tensors
    kernel.train_value(x, target)
    assert float(optimizer.state[net[0].weight]["step"]) == 2.0


def test_forward_reports_non_finite_outputs():
    net = _net(2, [8], 1, nn.ReLU, seed=4)
    kernel = FastMLP(net, th.optim.Adam(net.parameters()))
    kernel.forward(np.ones((1, 2), dtype=np.float32))
    assert kernel.finite
    kernel.forward(np.array([[np.nan, 0.0]], dtype=np.float32))
    assert not kernel.finite
    # a non-finite loss takes no step: neither the weights nor Adam's step counter move
    before = net[0].weight.detach().clone()
    kernel.train_value(np.ones((1, 2), dtype=np.float32), np.array([np.inf]))
    assert th.equal(before, net[0].weight) and float(kernel.optimizer.state[net[0].weight]["step"]) == 0
    kernel.train_value(np.ones((1, 2), dtype=np.float32), np.array([1.0]))
    assert not th.equal(before, net[0].weight)


def test_unsupported_networks_and_optimizers_are_named():
    net = _net(2, [8], 1, nn.ELU, seed=0)
    assert "activation" in unsupported_reason(net, th.optim.Adam(net.parameters()))
    net = _net(2, [8], 1, nn.ReLU, seed=0)
    assert "Adam" in unsupported_reason(net, th.optim.SGD(net.parameters(), lr=0.1))
    assert "weight decay" in unsupported_reason(net, th.optim.Adam(net.parameters(), weight_decay=0.1))
    assert unsupported_reason(net, th.optim.Adam(net.parameters())) is None
    with pytest.raises(ValueError, match="activation"):
        FastMLP(_net(2, [8], 1, nn.ELU, seed=0), th.optim.Adam(net.parameters()))


def _pair(algo, env_fn, n_envs: int, seed: int, **kwargs):
    models = []
    for fast in (True, False):
        env = make_vec_env(env_fn, n_envs=n_envs, seed=seed)
        # the reference: autograd and the plain (for-loop) torch.optim.Adam
        policy_kwargs = {} if fast else dict(fast_updates=False, optimizer_kwargs=dict(fused=False, foreach=False))
        models.append(algo("MlpPolicy", env, seed=seed, policy_kwargs=policy_kwargs, **kwargs))
    return models


@pytest.mark.parametrize("algo", ALGOS)
def test_learning_matches_the_autograd_reference(algo):
    # the paper's 400-300 networks on MountainCarContinuous, with 150-step episodes so that the
    # K-bounded return flushes its window (truncation) several times
    fast, reference = _pair(algo, lambda: gym.make("MountainCarContinuous-v0", max_episode_steps=150), 1, seed=5)
    fast.learn(600)
    reference.learn(600)
    assert isinstance(fast._learner, CompiledLearner) and isinstance(reference._learner, AutogradLearner)
    _assert_same_parameters(reference.policy, fast.policy)
    assert fast._n_actor_updates == reference._n_actor_updates > 0
    np.testing.assert_array_equal(fast.exploration_stds, reference.exploration_stds)


@pytest.mark.parametrize("algo", [ALGOS[1], TOCLA])
def test_learning_with_two_envs_matches_the_autograd_reference(algo):
    fast, reference = _pair(algo, MoveToTarget, 2, seed=7)
    fast.learn(400)
    reference.learn(400)
    _assert_same_parameters(reference.policy, fast.policy)
    assert fast._n_actor_updates == reference._n_actor_updates > 0


def test_unsupported_policy_falls_back_to_autograd():
    model = TOCLA("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=dict(net_arch=[16], activation_fn=nn.ELU))
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(100)
    assert isinstance(model._learner, AutogradLearner)
    assert any(not th.equal(a, b) for a, b in zip(before, model.policy.parameters(), strict=True))


def test_scheduled_learning_rates_match_the_autograd_reference():
    def schedule(progress: float) -> float:
        return 2e-3 * progress + 1e-4

    fast, reference = _pair(TOCLA, MoveToTarget, 1, seed=9, actor_learning_rate=schedule, critic_learning_rate=schedule)
    fast.learn(300)
    reference.learn(300)
    _assert_same_parameters(reference.policy, fast.policy)
    assert fast.policy.actor_optimizer.param_groups[0]["lr"] < 2e-4


# The compiled ObGD learner of the streaming recipe (sb3_tocla.common.fast_recipe) against ObGDLearner:
# the same calls on two copies of one policy. The kernels sum dot products, layer-norm moments and L1
# norms in another order than torch, so results differ by float32 roundings (~1e-7 relative per
# step, relative to the size of the terms summed: an element that is a small difference of large
# terms, as a trace's, differs by ~1e-7 of those terms). Tolerances: rtol 1e-4, and atol 1e-6 times
# the array's largest magnitude (at least 1). A wrong gradient, trace or step size moves the
# parameters by ObGD's step, ~1e-2 here, and fails.
RECIPE_RTOL, RECIPE_ATOL = 1e-4, 1e-6


def _recipe_policy(learn_std: bool, squash_mean: bool, normalization: str, seed: int = 0, **overrides):
    from sb3_tocla.common.policies import OnlineActorCriticPolicy
    from sb3_tocla.common.recipes import recipe_policy_kwargs

    th.manual_seed(seed)
    settings = dict(squash_mean=squash_mean, normalize_observations=normalization, **overrides)
    observation_space = gym.spaces.Box(-2.0, 3.0, (5,), np.float32)
    action_space = gym.spaces.Box(np.array([-1.0, 0.0, -2.0], np.float32), np.array([1.0, 2.0, 0.5], np.float32))
    return OnlineActorCriticPolicy(
        observation_space,
        action_space,
        lambda _: 1.0,
        lambda _: 1.0,
        **recipe_policy_kwargs("streaming", learn_std, settings),
    )


def _assert_close(actual, expected, what: str) -> None:
    atol = RECIPE_ATOL * max(1.0, float(np.max(np.abs(expected), initial=0.0)))
    np.testing.assert_allclose(actual, expected, rtol=RECIPE_RTOL, atol=atol, err_msg=what)


def _assert_same_recipe_state(reference, compiled) -> None:
    for (name, a), (_, b) in zip(reference.named_parameters(), compiled.named_parameters(), strict=True):
        _assert_close(b.detach().numpy(), a.detach().numpy(), name)
    for optimizer in ("actor_optimizer", "critic_optimizer"):
        state_a = getattr(reference, optimizer).state_dict()["state"]
        state_b = getattr(compiled, optimizer).state_dict()["state"]
        # the traces are ObGD's own state, created where ObGD creates them
        assert sorted(state_b) == sorted(state_a), optimizer
        for key in state_a:
            assert sorted(state_b[key]) == sorted(state_a[key]) == ["trace"]
            _assert_close(state_b[key]["trace"].numpy(), state_a[key]["trace"].numpy(), f"{optimizer} trace {key}")


# learning rate 1 (the recipe's): ObGD's bound is active at every step, and the step does not
# depend on the size of the gradient; 1e-4: it is not, and the step does
@pytest.mark.parametrize("learning_rate", [1.0, 1e-4])
@pytest.mark.parametrize("trace_decay, n", [(0.792, 1), (0.0, 1), (0.0, 3)])
@pytest.mark.parametrize("normalization", ["running", "bounds"])
@pytest.mark.parametrize("squash_mean", [False, True])
@pytest.mark.parametrize("learn_std", [True, False])
def test_recipe_kernels_match_obgd_learner(learn_std, squash_mean, normalization, trace_decay, n, learning_rate):
    from sb3_tocla.common.compiled_obgd import CompiledObGDLearner, compiled_obgd_unsupported_reason
    from sb3_tocla.common.learners import ObGDLearner

    reference_policy = _recipe_policy(learn_std, squash_mean, normalization)
    compiled_policy = copy.deepcopy(reference_policy)
    assert compiled_obgd_unsupported_reason(compiled_policy) is None
    reference = ObGDLearner(reference_policy, trace_decay)
    compiled = CompiledObGDLearner(compiled_policy, trace_decay)
    for learner in (reference, compiled):
        learner.set_learning_rates(learning_rate, learning_rate)
    rng = np.random.default_rng([learn_std, squash_mean, normalization == "running", int(trace_decay * 1000), n])
    # several samples: float64 observations (the running normalisation takes them as they are)
    dtype = np.float32 if n == 1 else np.float64
    obs = rng.uniform(-2.0, 3.0, (n, 5)).astype(dtype)
    with flush_denormals():
        for step in range(50):
            mean, finite = reference.means(obs)
            fast_mean, fast_finite = compiled.means(obs)
            assert finite and fast_finite and fast_mean.dtype == np.float32
            _assert_close(fast_mean, mean, f"means, step {step}")
            if learn_std:
                _assert_close(compiled.stds, reference.stds, f"stds, step {step}")
            stds = reference.stds if learn_std else np.full((n, 3), 0.4, np.float32)
            actions = (mean + stds * rng.normal(size=mean.shape)).astype(np.float32)
            next_obs = rng.uniform(-2.0, 3.0, (n, 5)).astype(dtype)
            if normalization == "running":
                for policy in (reference_policy, compiled_policy):
                    policy.update_observation_statistics(next_obs)
            batch = np.concatenate([next_obs, obs])
            values, _ = reference.values(batch)
            fast_values, fast_finite = compiled.values(batch)
            assert fast_finite and fast_values.dtype == np.float64
            _assert_close(fast_values, values, f"values, step {step}")
            targets = rng.normal(size=n) + 0.9 * values[:n]
            critic_values = reference.critic_step(obs, targets)
            _assert_close(compiled.critic_step(obs, targets), critic_values, f"critic_step, step {step}")
            denominator = n + (step % 4 == 3 and n > 1)
            if step % 3 == 2:
                # CACLA's step toward the actions (one of them the mean itself: distance 0, no part in the step)
                weights = rng.uniform(0.2, 2.0, n)
                if n > 1:
                    actions[1] = mean[1]
                loss = reference.actor_step(obs, actions, weights, denominator)
                fast_loss = compiled.actor_step(obs, actions, weights, denominator)
            else:
                advantages = targets - critic_values
                scheduled = np.full(n, 0.4)
                loss = reference.score_step(obs, actions, advantages, scheduled, 0.01, denominator)
                fast_loss = compiled.score_step(obs, actions, advantages, scheduled, 0.01, denominator)
            _assert_close(fast_loss, loss, f"actor loss, step {step}")
            if step % 10 == 9:
                _assert_same_recipe_state(reference_policy, compiled_policy)
                reference.episode_ended()
                compiled.episode_ended()
            obs = next_obs
        _assert_same_recipe_state(reference_policy, compiled_policy)
    # the policy's own forward pass agrees with the kernels'
    mean, _ = compiled.means(obs)
    with th.no_grad():
        expected = compiled_policy.actor_distribution(compiled_policy.scale_observation(th.as_tensor(obs)))[0]
    _assert_close(mean, expected.numpy(), "means after training")


def test_recipe_kernels_refuse_traces_with_several_samples():
    from sb3_tocla.common.compiled_obgd import CompiledObGDLearner
    from sb3_tocla.common.learners import ObGDLearner

    policy = _recipe_policy(True, False, "running")
    obs = np.ones((2, 5), np.float32)
    for learner in (ObGDLearner(copy.deepcopy(policy), 0.5), CompiledObGDLearner(copy.deepcopy(policy), 0.5)):
        before = [p.detach().clone() for p in learner.policy.parameters()]
        with pytest.raises(ValueError, match="one env"):
            learner.critic_step(obs, np.array([1.0, -1.0]))
        with pytest.raises(ValueError, match="one env"):
            learner.score_step(obs, np.zeros((2, 3), np.float32), np.array([1.0, -1.0]), np.ones(2), 0.01, 2)
        assert all(th.equal(a, b) for a, b in zip(before, learner.policy.parameters(), strict=True))
        assert all("trace" not in s for s in learner.policy.actor_optimizer.state.values())


def test_recipe_kernels_name_what_they_do_not_support():
    from sb3_tocla.common.compiled_obgd import CompiledObGDLearner, compiled_obgd_unsupported_reason

    assert compiled_obgd_unsupported_reason(_recipe_policy(True, False, "running")) is None
    # also without layer normalisation, with ReLU or Tanh
    assert (
        compiled_obgd_unsupported_reason(_recipe_policy(False, True, "none", layer_norm=False, activation_fn=nn.Tanh)) is None
    )
    policy = _recipe_policy(True, False, "running")
    policy.critic.double()
    assert "float32" in compiled_obgd_unsupported_reason(policy)
    with pytest.raises(ValueError, match="float32"):
        CompiledObGDLearner(policy)
    policy = _recipe_policy(True, False, "running")
    policy.actor[2] = nn.Tanh()  # the first hidden layer's LeakyReLU
    assert "activation" in compiled_obgd_unsupported_reason(policy)
    policy = _recipe_policy(True, False, "running", activation_fn=nn.ELU)
    assert "activation" in compiled_obgd_unsupported_reason(policy)
    policy = _recipe_policy(
        True, False, "running", optimizer_class=th.optim.Adam, optimizer_kwargs={}, critic_optimizer_kwargs={}
    )
    assert "ObGD" in compiled_obgd_unsupported_reason(policy)
