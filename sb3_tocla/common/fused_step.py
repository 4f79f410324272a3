"""The online loop's work of one environment step in two compiled calls, for the streaming recipe's common case.

With the recipe's small networks the kernels of :mod:`sb3_tocla.common.fast_recipe` cost less than
the Python around them: the loop's per-step bookkeeping, the return estimator, the statistics and
the learner's argument checks. For one env, :class:`~sb3_tocla.common.compiled_obgd.CompiledObGDLearner`
and a critic learning online, :class:`FusedStep` does a step's work in two numba calls:

- :meth:`FusedStep.act`: mu(S) (and the learned sigma(S)), A = mu + sigma noise, clipped to the box;
- :meth:`FusedStep.learn`: the running statistics take S', the reward is scaled, V(S'), the return
  estimator's update (TD(0) or the K-bounded lambda-return, :mod:`sb3_tocla.common.fast_lambda_return`),
  and for every state whose target became ready, oldest first, the critic's step and the actor
  rule's (the CACLA rule or the policy-gradient score step).

They call the same kernels with the same arguments in the same order as the Python loop does, so
a run is the same bit for bit with and without them (``tests/test_fused_step.py``). The Python
loop stays the reference and the general case (several envs, autograd, replay, variance scaling,
the paper's Adam learner); the loop around the env, the episode ends, the exploration schedule, the
logging and the callbacks stay in Python.

The waiting states and the estimator's state live in arrays during ``learn()`` and are written back
to the model's Python objects (:meth:`FusedStep.write_back`) when ``learn()`` ends or the model is
saved.
"""

from __future__ import annotations

from collections import deque

import numba
import numpy as np
from numba.core import types
from numba.experimental import structref

from sb3_tocla.common.actor_rules import cacla_weight
from sb3_tocla.common.compiled_obgd import CompiledObGDLearner
from sb3_tocla.common.fast_lambda_return import KBoundedState, kbounded_step, one_step_target
from sb3_tocla.common.fast_recipe import _INVALID_NORMAL, _actor_step, _critic_step, _means, _score_step, _values
from sb3_tocla.common.jit import JIT
from sb3_tocla.common.lambda_return import KBoundedLambdaReturn, OneStepReturn
from sb3_tocla.common.normalization import _merge_one, _scale_one
from sb3_tocla.common.step_state import StepState, check_finite

__all__ = ["FusedStep", "fused_unsupported_reason"]


#: the actor rules (an algorithm's ``_actor_rule_kind``): the CACLA rule (a step toward A where
#: delta > 0, actor_rules.cacla_weight), the policy-gradient score step
CACLA, SCORE = 0, 1
RULES = {"cacla": CACLA, "score": SCORE}
# the CACLA rule of the Python step, compiled
_cacla_weight = numba.njit(**JIT)(cacla_weight)
# what learn() reports
OK, VALUE_NOT_FINITE, CRITIC_NOT_FINITE, ACTOR_NOT_FINITE, INVALID_NORMAL = 0, 1, 2, 3, 4
# the slots of the statistics array: TrainStats' sums, then its update counters
STATS = ("critic_loss", "td_error", "positive", "samples", "actor_loss", "actor_steps")
CRITIC_LOSS, TD_ERROR, POSITIVE, SAMPLES, ACTOR_LOSS, ACTOR_STEPS = range(len(STATS))
N_UPDATES, N_ACTOR_UPDATES = len(STATS), len(STATS) + 1


@numba.njit(**JIT)
def _act(obs, noise, sigma, sampled, low, high, actor):  # pragma: no cover - compiled
    """A = clip(mu(S) + s noise) with s the learned sigma(S) or the scheduled one; the mean of s, finite."""
    means, stds, finite = _means(obs, actor)
    n_act = means.shape[1]
    actions = np.empty((1, n_act), dtype=np.float32)
    learned = np.empty((1, n_act), dtype=np.float32)
    std_sum = 0.0
    for k in range(n_act):
        s = stds[0, k] if stds.shape[0] > 0 else sigma
        std_sum += np.float64(s)
        a = means[0, k] + noise[k] * s
        learned[0, k] = a
        actions[0, k] = min(max(a, low[k]), high[k])
    if not sampled:
        # element by element: a slice assignment compiles numba's shape-mismatch error (string formatting), seconds
        for k in range(n_act):
            learned[0, k] = actions[0, k]
    return actions, learned, finite, std_sum / n_act, means


def _make_learn(rule: int, kbounded: bool):
    """
    The compiled ``_learn`` of one actor rule (:data:`CACLA` or :data:`SCORE`) and one critic target
    (the K-bounded lambda-return, or TD(0)). Both are constants of the function, not arguments, so
    that numba prunes the other branches before it types the function: a configuration compiles only
    its own rule's and target's kernels (StreamAC never the CACLA step, TOCLA never the score step,
    AC and CACLA never the K-bounded return), and each is cached under its own name.
    """

    def _learn(
        obs, action, reward, new_obs, next_obs, terminated, truncated, sigma,
        critic_lr, critic_kappa, actor_lr, actor_kappa, b,
    ):  # fmt: skip  # pragma: no cover - compiled
        """
        One step's learning, as the Python step does it (see the module's docstring), with the arrays and
        settings of ``b`` (a ``_LearnArgs``); returns a status and the value it concerns. ``horizon`` 0 is
        TD(0) (OneStepReturn), else the K-bounded return. ``rule`` and ``kbounded`` are constants of
        the compiled function (see :func:`_make_learn`).
        """
        running, obs_mean, obs_var, obs_count = b.running, b.obs_mean, b.obs_var, b.obs_count
        scaling, returns, ret_mean, ret_var, ret_count, gamma = (
            b.scaling,
            b.returns,
            b.ret_mean,
            b.ret_var,
            b.ret_count,
            b.gamma,
        )
        horizon, decay, value_weight, front_b, front_a, back = b.horizon, b.decay, b.value_weight, b.front_b, b.front_a, b.back
        maps, sizes, indices, targets = b.maps, b.sizes, b.indices, b.targets
        pending_obs, pending_actions, queue = b.pending_obs, b.pending_actions, b.queue
        sigmas, entropy_coef, trace_decay = b.sigmas, b.entropy_coef, b.trace_decay
        critic, actor, stats, scaled = b.critic, b.actor, b.stats, b.scaled
        sigmas[0] = sigma
        if running:
            _merge_one(obs_mean, obs_var, obs_count, new_obs.ravel())
        reward64 = np.float64(reward)
        if scaling:
            _scale_one(returns, ret_mean, ret_var, ret_count, reward64, terminated or truncated, gamma, scaled)
            reward64 = np.float64(scaled[0])
        values, finite = _values(next_obs, critic)
        if not finite:
            return VALUE_NOT_FINITE, values[0]
        # the waiting (S, A): a ring buffer, queue = (index of the oldest, count)
        capacity = pending_obs.shape[0]
        slot = (queue[0] + queue[1]) % capacity
        for j in range(pending_obs.shape[1]):  # element by element, as in _act
            pending_obs[slot, j] = obs[0, j]
        for k in range(pending_actions.shape[1]):
            pending_actions[slot, k] = action[0, k]
        queue[1] += 1
        if not kbounded:
            targets[0] = one_step_target(reward64, values[0], terminated, gamma)
            sizes[2] = 0 if (terminated or truncated) else sizes[2] + 1  # OneStepReturn's episode index
            n_ready = 1
        else:
            n_ready = kbounded_step(front_b, front_a, back, maps, sizes, reward64, values[0], terminated, truncated,
                                    decay, value_weight, horizon, indices, targets)  # fmt: skip
        weights = np.ones(1)
        for r in range(n_ready):
            head = queue[0]
            queue[0] = (head + 1) % capacity
            queue[1] -= 1
            s_obs = pending_obs[head : head + 1]
            s_action = pending_actions[head : head + 1]
            target = targets[r : r + 1]
            before, _ = _critic_step(s_obs, target, trace_decay, critic_lr, critic_kappa, critic)
            advantage = target[0] - before[0]
            critic_loss = 0.5 * (advantage * advantage) / 1
            if not np.isfinite(critic_loss):
                return CRITIC_NOT_FINITE, critic_loss
            if rule == CACLA:
                weights[0] = _cacla_weight(advantage)
                if weights[0] != 0.0:
                    loss, _ = _actor_step(s_obs, s_action, weights, 1.0, actor_lr, actor_kappa, actor)
                    if not np.isfinite(loss):
                        return ACTOR_NOT_FINITE, loss
                    stats[N_ACTOR_UPDATES] += 1.0
                    stats[ACTOR_LOSS] += loss
                    stats[ACTOR_STEPS] += 1.0
            elif advantage != 0.0:
                advantages = np.full(1, advantage)
                loss, status = _score_step(s_obs, s_action, advantages, sigmas, entropy_coef, 1.0, trace_decay,
                                                  actor_lr, actor_kappa, actor)  # fmt: skip
                if status == _INVALID_NORMAL:
                    return INVALID_NORMAL, loss
                if not np.isfinite(loss):
                    return ACTOR_NOT_FINITE, loss
                stats[N_ACTOR_UPDATES] += 1.0
                stats[ACTOR_LOSS] += loss
                stats[ACTOR_STEPS] += 1.0
            stats[N_UPDATES] += 1.0
            stats[CRITIC_LOSS] += critic_loss * 1
            stats[TD_ERROR] += advantage
            stats[POSITIVE] += 1.0 if advantage > 0.0 else 0.0
            stats[SAMPLES] += 1.0
        return OK, 0.0

    name = f"_learn_{'cacla' if rule == CACLA else 'score'}_{'kbounded' if kbounded else 'td0'}"
    _learn.__qualname__ = _learn.__name__ = name
    return numba.njit(**JIT)(_learn)


#: the compiled step's learning, by actor rule and whether the critic's target is the K-bounded return
_LEARN = {(rule, kbounded): _make_learn(rule, kbounded) for rule in (CACLA, SCORE) for kbounded in (False, True)}


# What _learn reads besides a step's own inputs, as one numba struct (as fast_recipe's bundles): a
# call then passes one object instead of some thirty arrays and settings.
_FIELDS = (
    "running", "obs_mean", "obs_var", "obs_count",
    "scaling", "returns", "ret_mean", "ret_var", "ret_count", "gamma",
    "horizon", "decay", "value_weight", "front_b", "front_a", "back", "maps", "sizes", "indices", "targets",
    "pending_obs", "pending_actions", "queue",
    "sigmas", "entropy_coef", "trace_decay", "critic", "actor", "stats", "scaled",
)  # fmt: skip


@structref.register
class _LearnArgsType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(t)) for name, t in fields)


class _LearnArgs(structref.StructRefProxy):
    """The arrays and settings of one FusedStep that _learn reads (see ``_FIELDS``)."""


structref.define_proxy(_LearnArgs, _LearnArgsType, list(_FIELDS))


@numba.njit(cache=True)
def _new_learn_args(
    running, obs_mean, obs_var, obs_count, scaling, returns, ret_mean, ret_var, ret_count, gamma,
    horizon, decay, value_weight, front_b, front_a, back, maps, sizes, indices, targets,
    pending_obs, pending_actions, queue, sigmas, entropy_coef, trace_decay, critic, actor, stats, scaled,
):  # fmt: skip  # pragma: no cover - compiled
    return _LearnArgs(
        running, obs_mean, obs_var, obs_count, scaling, returns, ret_mean, ret_var, ret_count, gamma,
        horizon, decay, value_weight, front_b, front_a, back, maps, sizes, indices, targets,
        pending_obs, pending_actions, queue, sigmas, entropy_coef, trace_decay, critic, actor, stats, scaled,
    )  # fmt: skip


def fused_unsupported_reason(state: StepState) -> str | None:
    """
    Why :class:`FusedStep` does not apply to a ``learn()`` of this state, or None when it does.

    :param state: the step's state, with the learner made for this ``learn()``
    :return: the reason, or None
    """
    if state.n_envs != 1:
        return "more than one env"
    if type(state.learner) is not CompiledObGDLearner:
        return "the learner is not CompiledObGDLearner"
    if state.compiled_rule is None:
        return "the actor rule has no compiled step"
    if not state.critic_learns_online:
        return "the critic does not learn online"
    if type(state.estimators[0]) not in (OneStepReturn, KBoundedLambdaReturn):
        return "the return estimator has no compiled step"
    if state.learns_from not in ("executed", "sampled"):
        return "unknown action to learn from"
    return None


class FusedStep:
    """
    The compiled engine of the online step, for one env (see the module's docstring): the same
    interface as :class:`~sb3_tocla.common.python_step.PythonStep`.

    :param state: the step's state; :func:`fused_unsupported_reason` must be None
    """

    def __init__(self, state: StepState) -> None:
        learner = state.learner
        assert isinstance(learner, CompiledObGDLearner)
        self.state = state
        self.learner = learner
        self._sampled = state.learns_from == "sampled"
        self._rule = RULES[state.compiled_rule]  # type: ignore[index]
        self._entropy_coef = float(state.entropy_coef)
        self._trace_decay = float(learner.trace_decay)
        self._low, self._high = state.action_low, state.action_high
        self._running = state.running_statistics
        # the reward scaler's arrays
        scaler = state.reward_scaler
        self._scaling = scaler is not None
        if scaler is not None:
            m = scaler.moments
            self._ret = (scaler.returns, m.mean.reshape(1), m.var.reshape(1), m.count.reshape(1))
        else:
            self._ret = (np.zeros(1), np.zeros(1), np.ones(1), np.ones(1))
        self._gamma = float(state.gamma)
        # the estimator and the waiting states, from the model's Python objects
        estimator = state.estimators[0]
        if isinstance(estimator, KBoundedLambdaReturn):
            self._horizon = estimator.horizon
            self._decay, self._value_weight = estimator._decay, estimator._value_weight
            self._state = KBoundedState.of(estimator)
        else:
            self._horizon, self._decay, self._value_weight = 0, 0.0, 0.0
            self._state = KBoundedState(np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(2), np.zeros(3, np.int64))
            self._state.sizes[2] = estimator._index
        capacity = max(1, self._horizon)
        self._learn_step = _LEARN[self._rule, self._horizon > 0]  # horizon 0: TD(0)
        obs_dim, act_dim = learner._obs_dim, learner._act_dim
        self._pending_obs = np.zeros((capacity, obs_dim))
        self._pending_actions = np.zeros((capacity, act_dim), np.float32)
        waiting = state.pending[0]
        for i, (o, a) in enumerate(waiting):
            self._pending_obs[i], self._pending_actions[i] = o.reshape(-1), a.reshape(-1)
        self._queue = np.array([0, len(waiting)], np.int64)
        self._indices, self._targets = np.zeros(capacity + 1, np.int64), np.zeros(capacity + 1)
        self._sigmas = np.ones(1)
        self._scaled = np.zeros(1, np.float32)
        self.stats = np.zeros(len(STATS) + 2)
        self.resume()
        #: whether sigma is learned (the loop then logs the mean of the sigma acted with)
        self.learns_std = learner._has_head
        self._acted_std = 0.0
        self._acted_raw: np.ndarray | None = None  # the raw observation act() took, and its checked array
        self._acted: np.ndarray | None = None
        self._bind()

    def _bind(self) -> None:
        """Take the learner's bundles (again: after the optimisers' states or the statistics' tensors were replaced)."""
        learner = self.learner
        # every trace the kernels will use exists before the first call, so that the bundles stay the same
        traced = self._trace_decay > 0.0
        if traced:
            for network in (learner._actor, learner._critic):
                learner._commit(network, network.traces()[1], 1)
        self._actor = learner._bundle(learner._actor, 1, traced and self._rule == SCORE)[0]
        self._actor_plain = learner._bundle(learner._actor, 1)[0]
        self._critic = learner._bundle(learner._critic, 1, traced)[0]
        policy = learner.policy
        # the running statistics, as flat views
        if self._running:
            moments = (policy.obs_mean.numpy(), policy.obs_var.numpy(), policy.obs_count.numpy())
            d = policy.normalized_dims  # the raw last dimensions have no statistics
            self._obs_stats = (moments[0].reshape(-1)[:d], moments[1].reshape(-1)[:d], moments[2].reshape(1))
        else:
            self._obs_stats = (np.zeros(0), np.zeros(0), np.zeros(1))
        self._bound = (policy.actor_optimizer.state, policy.critic_optimizer.state, policy._buffers.get("obs_mean"))
        state = self._state
        self._learn_args = _new_learn_args(
            self._running, *self._obs_stats,
            self._scaling, *self._ret, self._gamma,
            self._horizon, self._decay, self._value_weight, state.front_b, state.front_a, state.back, state.maps,
            state.sizes, self._indices, self._targets,
            self._pending_obs, self._pending_actions, self._queue,
            self._sigmas, self._entropy_coef, self._trace_decay, self._critic, self._actor, self.stats,
            self._scaled,
        )  # fmt: skip

    def _check_bindings(self) -> None:
        policy = self.learner.policy
        bound = self._bound
        if (
            policy.actor_optimizer.state is not bound[0]
            or policy.critic_optimizer.state is not bound[1]
            or policy._buffers.get("obs_mean") is not bound[2]
        ):
            self._bind()

    def sigmas_changed(self) -> None:
        """Nothing to do: each call takes the scheduled sigma itself."""

    def act(self, obs: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
        """
        The step's action, as :meth:`PythonStep.act <sb3_tocla.common.python_step.PythonStep.act>`, in one compiled call.

        :param obs: the raw observation S, shape (1, obs_dim)
        :param step: the step's number, for an error's message
        :return: the clipped action and the action the actor rule learns from
        """
        self._check_bindings()
        noise = self.state.noise_rng.standard_normal(self._low.shape, dtype=np.float32)
        sigma = np.float32(self.state.stds[0])
        self._acted_raw, self._acted = obs, self.learner._obs(obs)
        actions, learned, finite, self._acted_std, means = _act(
            self._acted, noise, sigma, self._sampled, self._low, self._high, self._actor_plain
        )
        if not finite:
            check_finite(finite, "actor", "its output is", means, step, hint=False)
        return actions, learned

    def learn(
        self,
        obs: np.ndarray,
        learned: np.ndarray,
        rewards: np.ndarray,
        reward_list: list[float],
        new_obs: np.ndarray,
        next_obs: np.ndarray,
        dones: np.ndarray,
        terminated: list[bool],
        truncated: list[bool],
        step: int,
    ) -> None:
        """
        One step's learning, as :meth:`PythonStep.learn <sb3_tocla.common.python_step.PythonStep.learn>`,
        in one compiled call (the arguments are those of one env).

        :param obs: the raw observation S the action was taken in, shape (1, obs_dim)
        :param learned: the action the actor rule learns from, float32, shape (1, act_dim)
        :param rewards: the env's reward, shape (1,)
        :param reward_list: the same as a list
        :param new_obs: the raw S' the env returned (the statistics take it)
        :param next_obs: the raw S' to bootstrap from (the terminal observation where a time limit's end is bootstrapped)
        :param dones: whether the episode ended (terminated or truncated)
        :param terminated: whether V(S') counts as 0
        :param truncated: the episode was cut, not terminated
        :param step: the step's number, for an error's message
        """
        learner = self.learner
        checked = learner._obs(new_obs)
        next_obs = checked if next_obs is new_obs else learner._obs(next_obs)
        # obs: the one act() took (checked there), when it is
        obs = self._acted if obs is self._acted_raw else learner._obs(obs)
        policy = learner.policy
        actor_group = policy.actor_optimizer.param_groups[0]
        critic_group = policy.critic_optimizer.param_groups[0]
        status, value = self._learn_step(
            obs, learned, reward_list[0], checked, next_obs, terminated[0], truncated[0], float(self.state.stds[0]),
            float(critic_group["lr"]), float(critic_group["kappa"]), float(actor_group["lr"]), float(actor_group["kappa"]),
            self._learn_args,
        )  # fmt: skip
        if status:
            self._refuse(status, value, step)

    def _refuse(self, status: int, value: float, step: int) -> None:
        """Raise the error the Python step raises for what the compiled step found not finite or invalid."""
        if status == VALUE_NOT_FINITE:
            check_finite(False, "critic", "V(S') is", np.array([value]), step, hint=False)
        if status == CRITIC_NOT_FINITE:
            check_finite(False, "critic", "its loss is", value, step)
        if status == ACTOR_NOT_FINITE:
            check_finite(False, "actor", "its loss is", value, step)
        if status == INVALID_NORMAL:
            self.learner._check(_INVALID_NORMAL)
        raise AssertionError(f"unknown status {status} of the compiled step")

    def acted_std(self) -> float | None:
        """The mean of the learned sigma this step acted with (None where sigma is scheduled)."""
        return self._acted_std if self.learns_std else None

    def resume(self) -> None:
        """Take the statistics and update counters again (after the logs were dumped and reset)."""
        stats = self.state.stats
        self.stats[:] = [*(stats.sums[name] for name in STATS), stats.updates, stats.actor_updates]

    def sync(self) -> None:
        """Put the statistics, the estimator's state and the waiting states into the model's Python objects."""
        stats = self.state.stats
        for i, name in enumerate(STATS):
            stats.sums[name] = float(self.stats[i])
        stats.updates = int(self.stats[N_UPDATES])
        stats.actor_updates = int(self.stats[N_ACTOR_UPDATES])
        estimator = self.state.estimators[0]
        if isinstance(estimator, KBoundedLambdaReturn):
            self._state.into(estimator)
        else:
            estimator._index = int(self._state.sizes[2])
        head, count = (int(x) for x in self._queue)
        capacity = len(self._pending_obs)
        waiting: deque = deque()
        for i in range(count):
            slot = (head + i) % capacity
            waiting.append((self._pending_obs[slot : slot + 1].copy(), self._pending_actions[slot : slot + 1].copy()))
        self.state.pending[0] = waiting
