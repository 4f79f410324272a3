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
