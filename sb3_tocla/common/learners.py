"""How the networks compute and learn: the learners the online loop calls.

The loop (:mod:`sb3_tocla.common.online`) only says *what* to compute: mu(S) to act, V(S') to
bootstrap, one critic step toward a batch of targets, one actor step on a weighted batch. A learner
says *how*, on the policy's own parameters and optimisers:

- :class:`AutogradLearner`: torch modules, autograd and the optimisers' ``step()``; any network,
  optimiser or device;
- :class:`CompiledLearner`: the numba kernels of :mod:`sb3_tocla.common.fast_mlp`, one call for the
  forward pass, the backward pass and Adam's step, on the same tensors.

:func:`make_learner` chooses between them once, when ``learn()`` starts. Both take raw
observations (the policy's scaling is applied inside) and never step on a non-finite loss; the loop
checks what they return and raises :class:`DivergenceError`.
"""

from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3.common.utils import update_learning_rate

from sb3_tocla.common.fast_mlp import FastMLP, unsupported_reason
from sb3_tocla.common.policies import OnlineActorCriticPolicy

__all__ = ["AutogradLearner", "CompiledLearner", "DivergenceError", "Learner", "make_learner"]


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

    def __init__(self, policy: OnlineActorCriticPolicy) -> None:
        self.policy = policy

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

    def weights_changed(self) -> None:
        """Say that the weights were changed by something else than this learner (forget reusable passes)."""


class AutogradLearner(Learner):
    """Autograd and the policy's optimisers: any network, any optimiser, any device."""

    def _features(self, obs: np.ndarray) -> th.Tensor:
        return self.policy.scale_observation(th.as_tensor(obs, device=self.policy.device))

    def means(self, obs: np.ndarray) -> tuple[np.ndarray, bool]:
        with th.no_grad():
            mean = self.policy.actor_mean(self._features(obs)).cpu().numpy()
        return mean, bool(np.isfinite(mean).all())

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
        loss = float(actor_loss.detach())
        if np.isfinite(loss):
            policy.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            policy.actor_optimizer.step()
        return loss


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
    for name in ("actor", "critic"):
        reason = unsupported_reason(getattr(policy, name), getattr(policy, f"{name}_optimizer"))
        if reason is not None:
            return f"{name}: {reason}"
    return None


def make_learner(policy: OnlineActorCriticPolicy) -> tuple[Learner, str | None]:
    """
    The compiled learner where the policy allows it, else the autograd one.

    Call it again after the parameters or optimiser states were replaced (load, ``set_parameters``):
    the compiled learner holds views of them.

    :param policy: the policy
    :return: the learner, and why the compiled one does not apply (None when it does)
    """
    reason = compiled_unsupported_reason(policy)
    return (AutogradLearner(policy) if reason is not None else CompiledLearner(policy)), reason
