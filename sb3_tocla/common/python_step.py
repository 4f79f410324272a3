"""The online step's computing in Python: any number of envs, any learner, any actor rule.

:class:`PythonStep` does the two halves of a step that are the engine's, around the env's step in
:meth:`~sb3_tocla.common.online.OnlineActorCritic._online_step`:

- :meth:`PythonStep.act`: A_t = clip(mu(S_t) + N(0, sigma^2), low, high) for every env;
- :meth:`PythonStep.learn`: the running statistics take S', the reward is scaled, V(S') is computed
  once, each env's return estimator hands out the targets that became ready, and for those states,
  oldest first, one critic step toward the target and the algorithm's actor update per round.

It works on a :class:`~sb3_tocla.common.step_state.StepState` only. It is the reference of the
compiled step (:mod:`sb3_tocla.common.fused_step`), which does the same in two numba calls where it applies.
"""

from __future__ import annotations

import math

import numpy as np

from sb3_tocla.common.step_state import StepState, check_finite

__all__ = ["PythonStep"]


class PythonStep:
    """
    The Python engine of the online step (see the module's docstring).

    :param state: the step's state for this ``learn()``
    """

    def __init__(self, state: StepState) -> None:
        self.state = state
        n_envs = state.n_envs
        self._env_rows = np.arange(n_envs)
        self._critic_rows = self._env_rows + n_envs
        self._acted_passes: tuple[list[np.ndarray], np.ndarray] = ([], self._env_rows)
        self.sigmas_changed()

    def sigmas_changed(self) -> None:
        """Take the scheduled sigmas again (after they decayed)."""
        self._stds_column = self.state.stds.astype(np.float32)[:, None]

    def act(self, obs: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
        """
        The action of every env: A_t = clip(mu(S_t) + N(0, sigma^2), low, high).

        :param obs: the raw observations S_t, shape (n_envs, obs_dim)
        :param step: the step's number, for an error's message
        :return: the clipped actions (float32, (n_envs, act_dim)) and the actions the actor rule
            learns from (see ``StepState.learns_from``)
        """
        state = self.state
        learner, pending, n_envs = state.learner, state.pending, state.n_envs
        # The first update of an env in this step, if any, is on its oldest waiting state (S_t when
        # none waits). mu and V of those states come from the same forward passes as mu(S_t) and
        # V(S_{t+1}), with the same weights, and a learner may reuse them: actor_rows and
        # critic_rows say where each env's oldest state is in those passes.
        # (A learner that does not reuse them is asked for mu(S_t) and V(S_{t+1}) only.)
        reuse = learner.reuses_passes
        heads = [pending[i][0][0] if pending[i] else obs[i : i + 1] for i in range(n_envs)] if reuse else []
        waiting = [i for i in range(n_envs) if pending[i]] if reuse else []
        actor_rows = self._env_rows
        if waiting:
            actor_rows = actor_rows.copy()
            actor_rows[waiting] = np.arange(n_envs, n_envs + len(waiting))
        self._acted_passes = (heads, actor_rows)

        means, finite = learner.means(np.concatenate([obs, *(heads[i] for i in waiting)]) if waiting else obs)
        actions = means[:n_envs]
        check_finite(finite, "actor", "its output is", actions, step, hint=False)
        noise = state.noise_rng.standard_normal(actions.shape, dtype=np.float32)
        noise *= self._stds_column if learner.stds is None else learner.stds[:n_envs]
        actions += noise
        # the policy-gradient score needs the sampled action: log N(clip(A); mu, sigma^2) has a
        # score whose mean is not zero near the bounds
        learned_actions = actions.copy() if state.learns_from == "sampled" else actions
        np.minimum(np.maximum(actions, state.action_low, out=actions), state.action_high, out=actions)
        return actions, learned_actions

    def learn(
        self,
        obs: np.ndarray,
        learned_actions: np.ndarray,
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
        Learn from every env's transition: the running statistics, the reward scaling, V(S'), the
        return estimators, and the update rounds of the states whose targets became ready.

        :param obs: the raw S_t the actions were taken in, shape (n_envs, obs_dim)
        :param learned_actions: the actions the actor rule learns from, shape (n_envs, act_dim)
        :param rewards: the env's rewards, shape (n_envs,)
        :param reward_list: the same as a list
        :param new_obs: the S' the env returned (the next episode's first where one ended): the statistics take it
        :param next_obs: the S' to bootstrap from (the terminal observation where a time limit's end is bootstrapped)
        :param dones: where an episode ended, shape (n_envs,) (terminated or truncated)
        :param terminated: whether V(S') counts as 0, per env
        :param truncated: whether the episode was cut short (and S' is bootstrapped), per env
        :param step: the step's number, for an error's message
        """
        state = self.state
        learner, pending, n_envs = state.learner, state.pending, state.n_envs
        heads, actor_rows = self._acted_passes
        reuse = learner.reuses_passes
        critic_rows = self._critic_rows
        if state.running_statistics:
            learner.policy.update_observation_statistics(new_obs)
        if state.reward_scaler is not None:
            reward_list = state.reward_scaler.scale(rewards, dones).tolist()
        next_values, finite = learner.values(np.concatenate([next_obs, *heads]) if reuse else next_obs)
        check_finite(finite, "critic", "V(S') is", next_values[:n_envs], step, hint=False)

        # Each env's estimator hands out the targets that became ready, oldest first, each paired
        # with the oldest waiting (S, A).
        state.observe_transitions(obs, reward_list, next_obs, terminated)
        next_value_list = next_values.tolist()
        ready: list[list[tuple[np.ndarray, np.ndarray, float]]] = []
        for i in range(n_envs):
            env_pending = pending[i]
            env_pending.append((obs[i : i + 1], learned_actions[i : i + 1]))
            targets = state.estimators[i].step(reward_list[i], next_value_list[i], terminated[i], truncated[i])
            ready.append([(*env_pending.popleft(), target) for _, target in targets])

        # Updates: one critic step (and the actor's steps) per round, each round taking at most one
        # ready state per env, oldest first (an episode end flushes up to K states of an env). The
        # first round's states are the heads above.
        stds = state.stds
        for r in range(max(map(len, ready))):
            envs = [i for i in range(n_envs) if len(ready[i]) > r]
            samples = [ready[i][r] for i in envs]
            if len(samples) == 1:
                sample_obs, sample_actions = samples[0][0], samples[0][1]
            else:
                sample_obs = np.concatenate([s[0] for s in samples])
                sample_actions = np.concatenate([s[1] for s in samples])
            every_env = len(envs) == n_envs
            self.update_round(
                sample_obs,
                sample_actions,
                np.array([s[2] for s in samples]),
                stds if every_env else stds[envs],
                step,
                None
                if r > 0 or not reuse
                else (critic_rows, actor_rows)
                if every_env
                else (critic_rows[envs], actor_rows[envs]),
            )

    def update_round(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        targets: np.ndarray,
        stds: np.ndarray,
        step: int,
        rows: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """
        One critic step toward ``targets`` and the actor's update, on a batch of ready states.

        :param obs: the states' raw observations, shape (m, obs_dim)
        :param actions: the actions taken, float32, shape (m, act_dim)
        :param targets: the critic's targets, float64, shape (m,)
        :param stds: the sigma each action was drawn with, shape (m,)
        :param step: the step's number, for an error's message
        :param rows: where these states are in this step's passes of the critic and of the actor
            (no step has been taken since them), or None
        """
        state = self.state
        if state.critic_learns_online:
            values = state.learner.critic_step(obs, targets, None if rows is None else rows[0])
        else:
            values = state.learner.values(obs)[0]
        advantages = targets - values
        advantage_list = advantages.tolist()
        critic_loss = 0.5 * sum(a * a for a in advantage_list) / len(advantage_list)
        check_finite(math.isfinite(critic_loss), "critic", "its loss is", critic_loss, step)

        state.update_actor(obs, actions, advantages, stds, None if rows is None else rows[1])
        state.stats.count_update(critic_loss, advantage_list)

    def acted_std(self) -> float | None:
        """The mean of the learned sigma this step acted with (None where sigma is scheduled)."""
        stds = self.state.learner.stds
        if stds is None:
            return None
        acted = stds[: self.state.n_envs].ravel().tolist()  # numpy's mean costs more than a small update
        return sum(acted) / len(acted)

    def sync(self) -> None:
        """Nothing to write back: the Python step works on the model's objects directly."""

    def resume(self) -> None:
        """Nothing to take again after the logs were dumped."""
