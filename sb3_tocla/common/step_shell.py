"""The shell of one online step around the env's step: shared by ``learn()`` and a live session.

:meth:`StepShell._act_step` goes before the env's step (the schedules, then the engine's actions)
and :meth:`StepShell._learn_step` after it (the engine's learning from the step's outcome, the
episode ends, the exploration schedule, the logs and the callbacks). ``learn()``'s loop
(:meth:`~sb3_tocla.common.online.OnlineActorCritic._online_step`) calls them around ``VecEnv.step``;
a live session (:class:`~sb3_tocla.common.live.LiveSession`) calls them around the user's own step,
with that step's outcome in ``VecEnv.step``'s form, so that both learn the same numbers.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from sb3_tocla.common.learners import Learner
from sb3_tocla.common.step_state import refuse_env_output
from sb3_tocla.common.train_log import TrainStats

__all__ = ["StepShell"]


class StepShell(BaseAlgorithm):
    """The two halves of an online step (see the module's docstring); a part of the online actor-critic models."""

    _engine: Any
    _learner: Learner | None
    _train_stats: TrainStats
    _scheduled_learning_rates: bool
    exploration_stds: np.ndarray | None
    exploration_std_min: float
    exploration_decay: float
    exploration_decay_per: str
    bootstrap_time_limits: bool

    def _act_step(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The progress and the scheduled rates, then the engine's actions in ``obs`` (see :meth:`_online_step`)."""
        assert self._engine is not None
        self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
        if self._scheduled_learning_rates:
            self._set_learning_rates()
        return self._engine.act(obs, self.num_timesteps + self.n_envs)

    def _learn_step(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        learned_actions: np.ndarray,
        new_obs: np.ndarray,
        rewards: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
        callback: BaseCallback,
        log_interval: int | None,
        checked: bool = False,
    ) -> bool:
        """
        What follows the env's step (``VecEnv.step``'s outputs): the engine's learning, the episode
        ends, the callbacks. False: stop training. ``checked``: the caller found ``new_obs`` and
        ``rewards`` finite (a live session checks what it is given first).
        """
        assert self._engine is not None
        engine, n_envs = self._engine, self.n_envs
        self.num_timesteps += n_envs
        reward_list = rewards.tolist()
        # one sum each (a sum of finite values may overflow: the slow check then finds nothing)
        if not checked and not (math.isfinite(sum(reward_list)) and math.isfinite(new_obs.sum())):
            assert self.env is not None
            refuse_env_output(self.env, new_obs, rewards, self.num_timesteps)
        self._update_info_buffer(infos, dones)

        # Bootstrap value of S_{t+1}: 0 if terminated, V(S_{t+1}) otherwise, also at a time-limit
        # truncation, where the VecEnv has already reset and S_{t+1} is the terminal observation
        # (with bootstrap_time_limits=False a truncation counts as a termination).
        done_list = dones.tolist()
        next_obs = new_obs
        # no episode ended (most steps): every entry False, one list for both (the engines only read them)
        terminated = truncated = done_list
        if True in done_list:
            terminated, truncated = list(done_list), [False] * n_envs
            for i in range(n_envs):
                if done_list[i] and self.bootstrap_time_limits and infos[i].get("TimeLimit.truncated", False):
                    if next_obs is new_obs:
                        next_obs = new_obs.copy()
                    terminated[i], truncated[i] = False, True
                    next_obs[i] = infos[i]["terminal_observation"]
                    if not np.isfinite(next_obs[i]).all():
                        assert self.env is not None
                        refuse_env_output(self.env, next_obs, rewards, self.num_timesteps, "terminal observation")
        engine.learn(
            obs, learned_actions, rewards, reward_list, new_obs, next_obs, dones, terminated, truncated, self.num_timesteps
        )

        self._end_step(done_list, log_interval)
        return self._finish_step(new_obs, dones, callback, locals())

    def _end_step(self, done_list: list[bool], log_interval: int | None) -> None:
        """
        A step's episode ends (the algorithm's hook, the learner's traces, sigma's episode decay, the
        logs), sigma's step decay and the learned sigma's statistics.

        :param done_list: whether each env's episode ended
        :param log_interval: dump the logs every ``log_interval`` finished episodes (None: never)
        """
        learner, engine, stds = self._learner, self._engine, self.exploration_stds
        assert learner is not None and engine is not None and stds is not None
        per_step = self.exploration_decay_per == "step"
        any_done = True in done_list
        if any_done:
            for i, done in enumerate(done_list):
                if done:
                    self._on_episode_end(i)
                    learner.episode_ended()
                    if not per_step:
                        stds[i] = max(self.exploration_std_min, stds[i] * self.exploration_decay)
                    self._episode_num += 1
                    if log_interval is not None and self._episode_num % log_interval == 0:
                        engine.sync()
                        self.dump_logs()
                        engine.resume()
        if per_step:
            if len(stds) == 1:  # np.maximum's arithmetic on the one sigma, without its cost
                stds[0] = max(self.exploration_std_min, stds[0] * self.exploration_decay)
            else:
                np.maximum(self.exploration_std_min, stds * self.exploration_decay, out=stds)
        if any_done or per_step:
            engine.sigmas_changed()
            # a plain attribute: nn.Module's __setattr__ would look for a parameter of that name first
            self.policy.__dict__["exploration_std"] = float(stds[0])
        acted_std = engine.acted_std()
        if acted_std is not None:
            self._train_stats.count_learned_std(acted_std)

    def _finish_step(self, new_obs: np.ndarray, dones: np.ndarray, callback: BaseCallback, step_locals: dict) -> bool:
        """The end of a step: the next observation, and the callbacks (which see the step's locals)."""
        self._last_obs = new_obs  # type: ignore[assignment]
        self._last_episode_starts = dones
        if self._vec_normalize_env is not None:
            self._last_original_obs = self._vec_normalize_env.get_original_obs()
        callback.update_locals(step_locals)
        return callback.on_step()
