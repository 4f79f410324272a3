"""How the networks compute and learn: the learners the online loop calls.

The loop (:mod:`sb3_tocla.common.online`) only says *what* to compute: mu(S) to act, V(S') to
bootstrap, one critic step toward a batch of targets, one actor step on a weighted batch. A learner
says *how*, on the policy's own parameters and optimisers:

- :class:`AutogradLearner`: torch modules, autograd and the optimisers' ``step()``; any network,
  optimiser or device;
- :class:`CompiledLearner`: the numba kernels of :mod:`sb3_tocla.common.fast_mlp`, one call for the
  forward pass, the backward pass and Adam's step, on the same tensors;
- :class:`ObGDLearner`: autograd and the overshooting-bounded step of
  :class:`~sb3_tocla.common.obgd.ObGD`, with eligibility traces for the backward view, and its
  compiled twin :class:`~sb3_tocla.common.compiled_obgd.CompiledObGDLearner` (the streaming recipe's
  networks: layer norm, LeakyReLU, a learned sigma).

:func:`~sb3_tocla.common.learner_choice.make_learner` chooses between them once, when ``learn()`` starts. Both take raw
observations (the policy's scaling is applied inside) and never step on a non-finite loss; the loop
checks what they return and raises :class:`DivergenceError`.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator

import numpy as np
import torch as th
from stable_baselines3.common.utils import update_learning_rate

from sb3_tocla.common.actor_rules import policy_gradient_weights
from sb3_tocla.common.fast_mlp import FastMLP, unsupported_reason
from sb3_tocla.common.obgd import ObGD, check_trace_decay
from sb3_tocla.common.policies import OnlineActorCriticPolicy

__all__ = [
    "AutogradLearner",
    "CompiledLearner",
    "DivergenceError",
    "Learner",
    "ObGDLearner",
    "compiled_unsupported_reason",
    "flush_denormals",
]


@contextlib.contextmanager
def flush_denormals() -> Iterator[None]:
    """
    Treat subnormal floats as zero inside the block, and restore the previous mode after it.

    With batch-1 updates many gradient entries are exactly zero, Adam's moments then decay into the
    subnormal range, and CPU arithmetic on subnormals is several times slower.
    """
    # torch has no getter for the mode: a subnormal times one is zero only when it is on
    previous = th.tensor([1e-39]).mul(1.0).item() == 0.0
    th.set_flush_denormal(True)
    try:
        yield
    finally:
        th.set_flush_denormal(previous)


class DivergenceError(FloatingPointError):
    """A network's output or loss became NaN or infinite during training."""


class Learner:
    """
    What the online loop asks of the networks; :class:`AutogradLearner` and :class:`CompiledLearner` do it.

    Rows: the first update of each env in a step is on a state whose mu and V were in the batch of
    the step's :meth:`means` and :meth:`values` calls, with the same weights. ``rows`` says where
    those states are in that batch; a learner may reuse the forward pass there (the compiled one
    does) or ignore it (autograd does).

    :param policy: the policy whose networks and optimisers learn
    """

    #: whether the steps may reuse the passes of :meth:`means` and :meth:`values` (``rows``); where
    #: they do not, the loop asks those calls for the current states only
    reuses_passes: bool = True

    def __init__(self, policy: OnlineActorCriticPolicy) -> None:
        self.policy = policy
        #: with a learned standard deviation: sigma(S) of the last :meth:`means` call, float32
        #: (n, act_dim); None when the algorithm schedules sigma
        self.stds: np.ndarray | None = None

    def set_learning_rates(self, actor: float, critic: float) -> None:
        """
        Set the optimisers' learning rates.

        :param actor: the actor's
        :param critic: the critic's
        """
        update_learning_rate(self.policy.actor_optimizer, actor)
        update_learning_rate(self.policy.critic_optimizer, critic)

    def means(self, obs: np.ndarray) -> tuple[np.ndarray, bool]:
        """
        mu(S), with no gradient.

        :param obs: raw observations, shape (n, obs_dim)
        :return: float32 means, shape (n, act_dim), and whether they are all finite
        """
        raise NotImplementedError

    def values(self, obs: np.ndarray) -> tuple[np.ndarray, bool]:
        """
        V(S), with no gradient.

        :param obs: raw observations, shape (n, obs_dim)
        :return: float64 values, shape (n,), and whether they are all finite
        """
        raise NotImplementedError

    def critic_step(self, obs: np.ndarray, targets: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """
        One optimiser step on 0.5 mean (target - V(S))^2, the targets held fixed (no step when not finite).

        :param obs: raw observations, shape (m, obs_dim)
        :param targets: float64 targets, shape (m,)
        :param rows: where these states are in the batch of the last :meth:`values` call, if they are
        :return: V(S) before the step, float64, shape (m,)
        """
        raise NotImplementedError

    def actor_step(
        self, obs: np.ndarray, actions: np.ndarray, weights: np.ndarray, denominator: int, rows: np.ndarray | None = None
    ) -> float:
        """
        One optimiser step on sum_i w_i 0.5 ||mu(S_i) - A_i||^2 / denominator (no step when not finite).

        :param obs: raw observations, shape (m, obs_dim)
        :param actions: the actions to move toward, shape (m, act_dim)
        :param weights: one non-zero weight per sample, shape (m,)
        :param denominator: the loss's denominator (the round's number of samples)
        :param rows: where these states are in the batch of the last :meth:`means` call, if they are
        :return: the loss before the step
        """
        raise NotImplementedError

    def score_step(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        advantages: np.ndarray,
        stds: np.ndarray,
        entropy_coef: float,
        denominator: int,
        rows: np.ndarray | None = None,
    ) -> float:
        """
        One policy-gradient step: on -sum_i delta_i y_i / denominator, with
        y_i = log pi(A_i | S_i) + entropy_coef * sign(delta_i) * H(pi(. | S_i)) (no step when not finite).

        With a scheduled sigma the entropy has no gradient and this is the actor step with the
        weights delta_i / sigma_i^2 (what this base class does).

        :param obs: raw observations, shape (m, obs_dim)
        :param actions: the sampled actions A, shape (m, act_dim)
        :param advantages: the non-zero advantages delta, shape (m,)
        :param stds: the scheduled sigma of each sample, shape (m,) (unused where sigma is learned)
        :param entropy_coef: the entropy term's coefficient
        :param denominator: the loss's denominator (the round's number of samples)
        :param rows: where these states are in the batch of the last :meth:`means` call, if they are
        :return: the loss before the step
        """
        return self.actor_step(obs, actions, policy_gradient_weights(advantages, stds), denominator, rows)

    def episode_ended(self) -> None:
        """Say that an episode ended (a learner with eligibility traces zeroes them)."""

    def weights_changed(self) -> None:
        """Say that the weights were changed by something else than this learner (forget reusable passes)."""


def _optimizer_step(optimizer: th.optim.Optimizer, loss: th.Tensor) -> float:
    # one optimiser step on the loss, none when it is not finite; the loss before the step
    value = float(loss.detach())
    if np.isfinite(value):
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    return value


class AutogradLearner(Learner):
    """Autograd and the policy's optimisers: any network, any optimiser, any device."""

    def _features(self, obs: np.ndarray) -> th.Tensor:
        return self.policy.scale_observation(th.as_tensor(obs, device=self.policy.device))

    def means(self, obs: np.ndarray) -> tuple[np.ndarray, bool]:
        with th.no_grad():
            mean, std = self.policy.actor_distribution(self._features(obs))
            mean = mean.cpu().numpy()
            if std is not None:
                self.stds = std.cpu().numpy()
        return mean, bool(np.isfinite(mean).all()) and (std is None or bool(np.isfinite(self.stds).all()))

    def values(self, obs: np.ndarray) -> tuple[np.ndarray, bool]:
        with th.no_grad():
            values = self.policy.value(self._features(obs)).cpu().numpy().astype(np.float64)
        return values, bool(np.isfinite(values).all())

    def critic_step(self, obs: np.ndarray, targets: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        policy = self.policy
        values_t = policy.value(self._features(obs))
        values = values_t.detach().cpu().numpy().astype(np.float64)
        critic_loss = 0.5 * (th.as_tensor(targets, device=policy.device, dtype=th.float32) - values_t).square().mean()
        if th.isfinite(critic_loss):
            policy.critic_optimizer.zero_grad(set_to_none=True)
            critic_loss.backward()
            policy.critic_optimizer.step()
        return values

    def actor_step(
        self, obs: np.ndarray, actions: np.ndarray, weights: np.ndarray, denominator: int, rows: np.ndarray | None = None
    ) -> float:
        policy = self.policy
        weights_t = th.as_tensor(weights, device=policy.device, dtype=th.float32)
        mean = policy.actor_mean(self._features(obs))
        actions_t = th.as_tensor(actions, device=policy.device, dtype=th.float32)
        actor_loss = (weights_t * 0.5 * (mean - actions_t).square().sum(dim=1)).sum() / denominator
        return _optimizer_step(policy.actor_optimizer, actor_loss)

    def _score_outputs(
        self, obs: np.ndarray, actions: np.ndarray, advantages: np.ndarray, stds: np.ndarray, entropy_coef: float
    ) -> th.Tensor:
        # y_i = log pi(A_i | S_i) + entropy_coef * sign(delta_i) * H(pi(. | S_i)), with the gradient
        policy = self.policy
        mean, std = policy.actor_distribution(self._features(obs))
        if std is None:
            std = th.as_tensor(stds, device=policy.device, dtype=th.float32)[:, None].expand_as(mean)
        distribution = th.distributions.Normal(mean, std)
        outputs = distribution.log_prob(th.as_tensor(actions, device=policy.device, dtype=th.float32)).sum(dim=1)
        if entropy_coef != 0.0 and policy.learn_std:
            signs = th.as_tensor(np.sign(advantages), device=policy.device, dtype=th.float32)
            outputs = outputs + entropy_coef * signs * distribution.entropy().sum(dim=1)
        return outputs

    def score_step(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        advantages: np.ndarray,
        stds: np.ndarray,
        entropy_coef: float,
        denominator: int,
        rows: np.ndarray | None = None,
    ) -> float:
        if not self.policy.learn_std:
            return super().score_step(obs, actions, advantages, stds, entropy_coef, denominator, rows)
        policy = self.policy
        outputs = self._score_outputs(obs, actions, advantages, stds, entropy_coef)
        actor_loss = -(th.as_tensor(advantages, device=policy.device, dtype=th.float32) * outputs).sum() / denominator
        return _optimizer_step(policy.actor_optimizer, actor_loss)


class ObGDLearner(AutogradLearner):
    """
    Autograd and :class:`~sb3_tocla.common.obgd.ObGD`: every update moves an output y toward a target
    by an error delta with the overshooting-bounded step.

    - critic: y = V(S), delta = target - V(S) (the TD error, or the K-bounded return's advantage);
    - CACLA's actor step toward A: y = u . mu(S) with u = (A - mu(S)) / ||A - mu(S)|| held fixed,
      delta = w ||A - mu(S)|| (the distance to the target, docs/streaming.md derives it);
    - the policy-gradient step: y = log pi(A | S) (+ the entropy term), delta = the advantage.

    With ``trace_decay`` c > 0 the critic's and the policy-gradient steps use eligibility traces
    e <- c e + grad y (the backward view; one sample per step, zeroed at episode ends).
    Several samples at once (several envs, no traces) take one step on sum_i delta_i grad y_i / m,
    bounded with the largest abs(delta_i).

    :param policy: the policy, with :class:`~sb3_tocla.common.obgd.ObGD` as both optimisers
    :param trace_decay: c = gamma * lambda of the traces, 0 for none
    """

    def __init__(self, policy: OnlineActorCriticPolicy, trace_decay: float = 0.0) -> None:
        super().__init__(policy)
        # the compiled kernels and the fused step read it from here: refused once, before any step
        self.trace_decay = check_trace_decay(trace_decay)

    def _bounded_step(self, optimizer: ObGD, outputs: th.Tensor, errors: np.ndarray, denominator: int, decay: float) -> None:
        scale = float(np.max(np.abs(errors)))
        if not (math.isfinite(scale) and scale > 0.0):
            return  # no error: no step (a non-finite one is the loop's to report)
        optimizer.zero_grad(set_to_none=True)
        if len(errors) == 1 and denominator == 1:
            outputs.sum().backward()
            optimizer.step_toward(float(errors[0]), decay)
            return
        if decay > 0.0:
            raise ValueError("eligibility traces take one sample per step: train with one env")
        weights = th.as_tensor(errors / (scale * denominator), device=self.policy.device, dtype=th.float32)
        (outputs * weights).sum().backward()
        optimizer.step_toward(scale, 0.0)

    def critic_step(self, obs: np.ndarray, targets: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        values_t = self.policy.value(self._features(obs))
        values = values_t.detach().cpu().numpy().astype(np.float64)
        self._bounded_step(self.policy.critic_optimizer, values_t, targets - values, len(values), self.trace_decay)
        return values

    def actor_step(
        self, obs: np.ndarray, actions: np.ndarray, weights: np.ndarray, denominator: int, rows: np.ndarray | None = None
    ) -> float:
        policy = self.policy
        mean = policy.actor_distribution(self._features(obs))[0]
        differences = th.as_tensor(actions, device=policy.device, dtype=th.float32) - mean.detach()
        distances = differences.norm(dim=1)
        loss = float((th.as_tensor(weights, dtype=th.float32) * 0.5 * distances.square()).sum()) / denominator
        keep = (distances > 0.0).cpu().numpy()
        if np.isfinite(loss) and keep.any():
            directions = differences[keep] / distances[keep, None]
            outputs = (directions * mean[keep]).sum(dim=1)
            errors = weights[keep] * distances[keep].cpu().numpy().astype(np.float64)
            self._bounded_step(policy.actor_optimizer, outputs, errors, denominator, 0.0)
        return loss

    def score_step(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        advantages: np.ndarray,
        stds: np.ndarray,
        entropy_coef: float,
        denominator: int,
        rows: np.ndarray | None = None,
    ) -> float:
        outputs = self._score_outputs(obs, actions, advantages, stds, entropy_coef)
        loss = float(-(th.as_tensor(advantages, dtype=th.float32) * outputs.detach()).sum()) / denominator
        if np.isfinite(loss):
            self._bounded_step(self.policy.actor_optimizer, outputs, advantages, denominator, self.trace_decay)
        return loss

    def episode_ended(self) -> None:
        self.policy.actor_optimizer.reset_traces()
        self.policy.critic_optimizer.reset_traces()


class CompiledLearner(Learner):
    """
    The compiled kernels of :mod:`sb3_tocla.common.fast_mlp` (MLP with ReLU or Tanh, ``torch.optim.Adam``, CPU).

    The first update of each env in a step reuses the forward pass of :meth:`means` or :meth:`values`
    (its ``rows``) instead of computing it again.

    :param policy: the policy; :func:`unsupported_reason` of both networks must be None
    """

    def __init__(self, policy: OnlineActorCriticPolicy) -> None:
        super().__init__(policy)
        scaling = dict(input_scale=policy.obs_scale_np, input_offset=policy.obs_offset_np)
        self.actor = FastMLP(
            policy.actor,
            policy.actor_optimizer,
            **scaling,
            output="tanh_box",
            low=policy.action_low.cpu().numpy(),
            half_range=policy.action_half_range.cpu().numpy(),
        )
        self.critic = FastMLP(policy.critic, policy.critic_optimizer, **scaling)

    def means(self, obs: np.ndarray) -> tuple[np.ndarray, bool]:
        return self.actor.forward(obs, keep=True), self.actor.finite

    def values(self, obs: np.ndarray) -> tuple[np.ndarray, bool]:
        return self.critic.forward(obs, keep=True)[:, 0].astype(np.float64), self.critic.finite

    def critic_step(self, obs: np.ndarray, targets: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        return self.critic.train_value(obs, targets, rows).astype(np.float64)

    def actor_step(
        self, obs: np.ndarray, actions: np.ndarray, weights: np.ndarray, denominator: int, rows: np.ndarray | None = None
    ) -> float:
        return self.actor.train_mean(obs, actions, weights, denominator, rows)

    def weights_changed(self) -> None:
        self.actor.drop_kept()
        self.critic.drop_kept()


def compiled_unsupported_reason(policy: OnlineActorCriticPolicy) -> str | None:
    """
    Why the compiled learner cannot train ``policy``, or None when it can.

    :param policy: the policy
    :return: the reason, or None
    """
    if not policy.fast_updates:
        return "fast_updates is False"
    for option, reason in (
        (policy.learn_std, "the standard deviation is learned"),
        (not policy.squash_mean, "the mean is not squashed"),
        (policy.observation_normalization == "running", "observations are normalised by running statistics"),
        (policy.layer_norm, "the networks have layer normalisation"),
    ):
        if option:
            return reason
    for name in ("actor", "critic"):
        reason = unsupported_reason(getattr(policy, name), getattr(policy, f"{name}_optimizer"))
        if reason is not None:
            return f"{name}: {reason}"
    return None
