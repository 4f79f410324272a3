"""Learning inside a loop the user owns: a live session of act() and observe() calls.

``learn()`` owns the loop: it steps the env, the model acts and learns. On a robot, in a control loop
at a fixed rate, or in a process that is not a gymnasium env, the user's code owns the loop instead,
and the model is told each step's outcome::

    with model.live(total_timesteps=100_000) as session:
        obs, _ = env.reset(seed=0)
        session.reset(obs)
        while session.running:
            action = session.act(obs)
            obs, reward, terminated, truncated, info = env.step(action)
            session.observe(reward, obs, terminated, truncated, info)
            if terminated or truncated:
                obs, _ = env.reset()
                session.reset(obs)

A session calls the same two halves of a step as ``learn()``
(:class:`~sb3_tocla.common.step_shell.StepShell`) with the step's outcome in ``VecEnv.step``'s form,
so that driving an env by hand learns the same parameters, bit for bit, as ``learn()`` on that env
and seed. One difference of timing follows: at an episode end ``learn()``'s running statistics take
the next episode's first observation before the last updates of the episode (as ``VecNormalize``
does), so a session learns from an episode's last step when :meth:`LiveSession.reset` gives that
observation; its callbacks run then too.
"""

from __future__ import annotations

import math
import time
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import MaybeCallback

__all__ = ["LiveSession", "SpacesEnv"]

# where a session stands: before its first call, an action waiting for its outcome, an episode in
# progress with no action waiting, an episode ended (its last step waits for the next first observation),
# stopped (a callback said so, or total_timesteps were done), closed
_FLOAT32_MAX = float(np.finfo(np.float32).max)
_NEW, _ACTED, _READY, _ENDED, _STOPPED, _CLOSED = "new", "acted", "ready", "ended", "stopped", "closed"


class SpacesEnv(gym.Env):
    """
    An env that holds only the spaces of a system the user steps, for a model that learns through
    :meth:`~sb3_tocla.common.online.OnlineActorCritic.live` (an SB3 model is made with an env, which
    gives it its spaces): ``TOCLA("MlpPolicy", SpacesEnv(observation_space, action_space))``.
    ``learn()`` on it stops at the first step, saying so.

    :param observation_space: the observations' Box
    :param action_space: the actions' Box
    """

    def __init__(self, observation_space: gym.spaces.Space, action_space: gym.spaces.Space) -> None:
        self.observation_space = observation_space
        self.action_space = action_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return np.zeros(self.observation_space.shape, self.observation_space.dtype), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        raise RuntimeError(
            "SpacesEnv holds only the spaces of a system your own code steps: learn from it with model.live() "
            "(docs/live.md), not learn()"
        )


class _GivenFirstObservation:
    """Stands in for the model's env while a session starts: SB3's set-up resets it to the user's observation."""

    num_envs = 1

    def __init__(self, env: Any, obs: np.ndarray) -> None:
        self._env, self._obs = env, obs

    def reset(self) -> np.ndarray:
        return self._obs

    def __getattr__(self, name: str) -> Any:
        return getattr(self._env, name)


class LiveSession:
    """
    A live session of a model (made by :meth:`~sb3_tocla.common.online.OnlineActorCritic.live`): the
    user's loop acts and tells the outcome; the model learns as ``learn()`` would (see the module's
    docstring).

    Every call checks its input and the order of the calls before it changes anything: a refused
    call raises (a ValueError for bad values, a RuntimeError for a call out of order) and leaves the
    session as it was, so that it can be made again with values that are right.

    :param model: the model (one env's spaces)
    :param total_timesteps: the steps the session plans, which the learning-rate schedules' progress
        counts (None: no end, for constant learning rates)
    :param callback: callback(s) called at every step, as ``learn()``'s (a False stops the session)
    :param log_interval: dump the logs every ``log_interval`` finished episodes (None: never)
    :param tb_log_name: the name of the run for tensorboard
    :param reset_num_timesteps: start the step counter (and the episodes) anew; False goes on from
        the model's last ``learn()`` or session (its first call may then be :meth:`act`, which goes on
        with the episode in progress)
    """

    def __init__(
        self,
        model: Any,
        total_timesteps: int | None = None,
        callback: MaybeCallback = None,
        log_interval: int | None = 4,
        tb_log_name: str = "",
        reset_num_timesteps: bool = True,
    ) -> None:
        name = type(model).__name__
        if model._engine is not None or model._live_session is not None:
            raise RuntimeError(
                f"{name} is inside learn() or has a live session open: a model learns in one loop at a time "
                "(close the other session first)"
            )
        if model.n_envs != 1:
            raise ValueError(
                f"a live session drives one system: the model has {model.n_envs} envs; make it with one env, or with "
                "SpacesEnv(observation_space, action_space)"
            )
        if total_timesteps is None:
            scheduled = [arg for arg in ("actor_learning_rate", "critic_learning_rate") if callable(getattr(model, arg))]
            if scheduled:
                raise ValueError(
                    f"{scheduled[0]} is a schedule of the remaining progress: give live() total_timesteps, the steps "
                    "the session plans"
                )
        elif not (isinstance(total_timesteps, (int, np.integer)) and total_timesteps > 0):
            raise ValueError(f"total_timesteps must be a positive int or None, got {total_timesteps!r}")
        if log_interval is not None and not (isinstance(log_interval, (int, np.integer)) and log_interval > 0):
            raise ValueError(f"log_interval must be a positive int or None, got {log_interval!r}")
        self.model = model
        self._total = total_timesteps
        self._callback_arg = callback
        self._callback: BaseCallback | None = None
        self._log_interval = log_interval
        self._tb_log_name = tb_log_name or name
        self._reset_num_timesteps = bool(reset_num_timesteps)
        self._stage = _NEW
        self._why_stopped = ""
        space = model.observation_space
        self._obs_shape, self._obs_dtype = tuple(space.shape), space.dtype
        self._batch_shape = (1, *self._obs_shape)
        self._action_shape = tuple(model.action_space.shape)
        # the step in progress: the observation acted in, the actions; an ended episode's last step's outcome
        self._obs: np.ndarray | None = None
        self._actions: tuple[np.ndarray, np.ndarray] | None = None
        self._ended: tuple[np.ndarray, np.ndarray, dict[str, Any]] | None = None
        # the episode's return and length, for the logs (as SB3's Monitor records them)
        self._episode_return, self._episode_length = 0.0, 0
        self._start_time = time.time()
        model._live_session = self

    # ---- the calls -----------------------------------------------------------------------------------

    @property
    def running(self) -> bool:
        """Whether the session takes more steps (False once a callback stopped it, its steps are done, or it is closed)."""
        return self._stage not in (_STOPPED, _CLOSED)

    @property
    def num_timesteps(self) -> int:
        """The model's step counter (an ended episode's last step counts once :meth:`reset` has learned from it)."""
        return int(self.model.num_timesteps)

    def reset(self, obs: np.ndarray) -> bool:
        """
        An episode begins in ``obs``: the session's first call, and the call after every episode end,
        which first learns from the ended episode's last step (its updates need this observation, see
        the module's docstring) and runs that step's callbacks.

        :param obs: the episode's first observation, of the observation space's shape
        :return: whether the session goes on (False: a callback stopped it, or its steps are done)
        """
        self._check_open("reset")
        if self._stage in (_ACTED, _READY):
            what = "the last action has not been observed" if self._stage == _ACTED else "the episode is in progress"
            raise RuntimeError(
                f"reset(): {what}; an episode ends with observe(..., terminated=True) or observe(..., truncated=True), "
                "then reset() gives the next one's first observation"
            )
        batch = self._observation("reset", "obs", obs)
        if self._stage == _NEW:
            self._start(batch, new_episode=True)
            self._stage = _READY
            return True
        assert self._obs is not None and self._actions is not None and self._ended is not None
        rewards, dones, info = self._ended
        self._ended, self._stage = None, _READY
        going = self._learn(self._obs, self._actions, batch, rewards, dones, [info])
        if not going:
            self._stage = _STOPPED
        return going

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """
        The action in ``obs``: exploring, for the step the next :meth:`observe` completes; or, with
        ``deterministic=True``, the policy's mean action (``predict()``'s), which changes nothing and
        learns nothing (for an evaluation inside the same loop).

        :param obs: the observation the action is taken in, of the observation space's shape
        :param deterministic: the mean action, learning nothing
        :return: the action, of the action space's shape, within its bounds
        """
        if deterministic:
            self._observation("act", "obs", obs)
            return self.model.predict(obs, deterministic=True)[0]
        self._check_open("act")
        if self._stage == _ACTED:
            raise RuntimeError(
                "act(): the last action has not been observed: call observe() with its outcome before the next act() "
                "(act(obs, deterministic=True) acts without learning)"
            )
        if self._stage == _ENDED:
            raise RuntimeError("act(): the episode has ended: give the next one's first observation with reset(obs)")
        batch = self._observation("act", "obs", obs)
        if self._stage == _NEW:
            model = self.model
            if self._reset_num_timesteps or model._return_estimators is None:
                raise RuntimeError(
                    "act(): no episode is in progress: start one with reset(obs) (act() first goes on with the model's "
                    "episode in progress, in a session with reset_num_timesteps=False)"
                )
            self._start(batch, new_episode=False)
        assert self._callback is not None
        self._callback.on_rollout_start()
        try:
            actions = self.model._act_step(batch)
        except Exception:
            self.close()
            raise
        self._obs, self._actions = batch, actions
        self._stage = _ACTED
        return actions[0].reshape(self._action_shape).copy()

    def observe(
        self,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool = False,
        truncated: bool = False,
        info: dict[str, Any] | None = None,
    ) -> bool:
        """
        The outcome of the last action: the model learns from it now, as ``learn()`` would (the
        Forward TD(lambda) algorithms' updates K steps late, as always), or, at an episode end, when
        :meth:`reset` gives the next episode's first observation.

        :param reward: the reward, a finite number
        :param next_obs: the observation after the action, of the observation space's shape
        :param terminated: the episode ended in a terminal state (its value is 0)
        :param truncated: the episode was cut short (a time limit, an operator); not with ``terminated``
        :param info: the step's info dict, which the callbacks see (``is_success`` at an episode end
            counts for ``rollout/success_rate``)
        :return: whether the session goes on (False: a callback stopped it, or its steps are done)
        """
        self._check_open("observe")
        if self._stage != _ACTED:
            raise RuntimeError("observe(): no action waits for its outcome: call act(obs) first")
        if terminated and truncated:
            raise ValueError(
                "observe(): terminated and truncated are both True: an episode that ends in a terminal state at its "
                "time limit is terminated (learn() counts it so): pass truncated=False"
            )
        try:
            value = float(reward)
        except (TypeError, ValueError):
            raise ValueError(f"observe(): reward must be a number, got {reward!r}") from None
        if not (math.isfinite(value) and abs(value) <= _FLOAT32_MAX):
            what = "is not finite" if not math.isfinite(value) else "is beyond float32's range (VecEnv rewards are float32)"
            raise ValueError(
                f"observe(): reward {what} at step {self.num_timesteps + 1}: {reward!r}; nothing was learned from this "
                "step: observe it again with a finite reward"
            )
        rewards = np.array([value], np.float32)  # a VecEnv's rewards are float32
        next_batch = self._observation("observe", "next_obs", next_obs)
        assert self._obs is not None and self._actions is not None
        info = dict(info) if info is not None else {}
        self._episode_return += value
        self._episode_length += 1
        done = bool(terminated or truncated)
        info["TimeLimit.truncated"] = bool(truncated)
        if not done:
            going = self._learn(self._obs, self._actions, next_batch, rewards, np.zeros(1, bool), [info])
            self._stage = _READY if going else _STOPPED
            return going
        # VecEnv's form of an episode end: the terminal observation in the info, Monitor's record of the episode
        info["terminal_observation"] = next_batch[0]
        info["episode"] = {
            "r": round(self._episode_return, 6),
            "l": self._episode_length,
            "t": round(time.time() - self._start_time, 6),
        }
        self._episode_return, self._episode_length = 0.0, 0
        self._ended = (rewards, np.ones(1, bool), info)
        self._stage = _ENDED
        return True

    def close(self) -> None:
        """
        End the session: the compiled step's state is written back to the model (as at the end of
        ``learn()``) and the callbacks' ``on_training_end`` runs. An ended episode whose last step
        waits for the next first observation learns from it first, its terminal observation standing
        in for that one. The model can then ``save()``, ``learn()`` or start another session.
        """
        if self._stage == _CLOSED:
            return
        model = self.model
        try:
            if self._stage == _ENDED and model._engine is not None:
                assert self._obs is not None and self._actions is not None and self._ended is not None
                rewards, dones, info = self._ended
                self._ended, self._stage = None, _READY
                self._learn(self._obs, self._actions, info["terminal_observation"][None].copy(), rewards, dones, [info])
        finally:
            self._stage = _CLOSED
            model._live_session = None
            if model._engine is not None:
                model._engine.sync()
                model._engine = None
                assert self._callback is not None
                self._callback.on_training_end()

    def __enter__(self) -> LiveSession:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # ---- the work --------------------------------------------------------------------------------------

    def _check_open(self, call: str) -> None:
        if self._stage == _CLOSED:
            raise RuntimeError(f"{call}(): the session is closed: start another with model.live()")
        if self._stage == _STOPPED:
            raise RuntimeError(
                f"{call}(): the session stopped at step {self.num_timesteps} ({self._why_stopped}): what it learned is "
                "kept; close it, and go on with model.live(reset_num_timesteps=False)"
            )

    def _observation(self, call: str, name: str, obs: Any) -> np.ndarray:
        """``obs`` checked, as a new batch of one in the observation space's dtype (as a VecEnv gives it)."""
        array = obs if type(obs) is np.ndarray else np.asarray(obs)
        if array.shape != self._obs_shape:
            raise ValueError(
                f"{call}(): {name} must have the observation space's shape {self._obs_shape}, got shape {array.shape}"
            )
        if array.dtype == self._obs_dtype:
            batch = array.reshape(self._batch_shape).copy()
        elif array.dtype.kind in "biuf":
            batch = array.astype(self._obs_dtype).reshape(self._batch_shape)
        else:
            raise ValueError(f"{call}(): {name} must hold real numbers, got dtype {array.dtype}")
        # one sum of a list (a sum of finite values may overflow: the slow check then finds nothing)
        if not math.isfinite(sum(batch.ravel().tolist())) and not np.isfinite(batch).all():
            raise ValueError(
                f"{call}(): {name} is not finite at step {self.num_timesteps + 1}: {array}; nothing was learned from it: "
                "give a finite observation"
            )
        return batch

    def _start(self, batch: np.ndarray, new_episode: bool) -> None:
        """``learn()``'s set-up, with the user's observation where ``learn()`` would reset the env."""
        model = self.model
        model._last_obs = None if new_episode else batch  # None: SB3's set-up "resets" the env, to batch
        env = model.env
        model.env = _GivenFirstObservation(env, batch)
        try:
            total = self._total if self._total is not None else np.iinfo(np.int64).max // 2
            total, self._callback = model._setup_learn(total, self._callback_arg, self._reset_num_timesteps, self._tb_log_name)
        finally:
            model.env = env
        if new_episode and not self._reset_num_timesteps:
            model._learner.episode_ended()  # no trace of the model's last episode carries over
        self._total = None if self._total is None else total
        self._callback.on_training_start(locals(), globals())

    def _learn(
        self,
        obs: np.ndarray,
        actions: tuple[np.ndarray, np.ndarray],
        new_obs: np.ndarray,
        rewards: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> bool:
        """The step's learning, episode end and callbacks (``learn()``'s); whether the session goes on."""
        model, callback = self.model, self._callback
        assert callback is not None
        try:
            taken, learned = actions
            going = model._learn_step(
                obs, taken, learned, new_obs, rewards, dones, infos, callback, self._log_interval, checked=True
            )
        except Exception:
            self.close()
            raise
        callback.on_rollout_end()
        if not going:
            self._why_stopped = "a callback returned False"
        elif self._total is not None and model.num_timesteps >= self._total:
            going, self._why_stopped = False, f"its total_timesteps, {self._total}, are done"
        return going
