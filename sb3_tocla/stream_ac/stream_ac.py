"""StreamAC: stream AC(lambda), the streaming actor-critic with eligibility traces and ObGD."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_tocla.ac.ac import AC
from sb3_tocla.common.checks import check_range
from sb3_tocla.common.obgd import ObGD
from sb3_tocla.common.policies import OnlineActorCriticPolicy
from sb3_tocla.stream_ac.policies import MlpPolicy


class StreamAC(AC):
    """
    Stream AC(lambda) (Elsayed, Vasan and Mahmood, 2024): the one-step actor-critic with eligibility
    traces on both networks and the overshooting-bounded step, on the streaming recipe.

    Every step, with delta_t = R_{t+1} + gamma V(S_{t+1}) - V(S_t) (V(S_{t+1}) = 0 at a termination,
    and by default at a time-limit truncation too):

    - critic: z_v <- gamma lambda z_v + grad V(S_t), then theta_v <- theta_v + s_v delta_t z_v;
    - actor: z_pi <- gamma lambda z_pi + grad [log pi(A_t | S_t) + beta sign(delta_t) H(pi(S_t))],
      then theta_pi <- theta_pi + s_pi delta_t z_pi;

    with s the ObGD step size of each network (:class:`~sb3_tocla.common.obgd.ObGD`: alpha, or less
    where alpha would overshoot) and both traces zeroed at every episode's end. The networks, the
    normalisation and the learned sigma are the streaming recipe's (docs/streaming.md); every
    ``policy_kwargs`` entry overrides one of the recipe's. Traces follow one stream: StreamAC trains
    on one env.

    :param policy: the policy model to use (``"MlpPolicy"`` or a policy class)
    :param env: the environment to learn from (if registered in Gym, can be str); one env
    :param actor_learning_rate: ObGD's step size alpha of the actor, a float or a schedule of the
        remaining progress (None: the recipe's 1.0)
    :param critic_learning_rate: ObGD's step size alpha of the critic (None: the recipe's 1.0)
    :param gamma: discount factor, in [0, 1]
    :param td_lambda: lambda of both traces, in [0, 1] (None: the recipe's 0.8)
    :param entropy_coef: beta, the entropy term's coefficient (None: the recipe's 0.01)
    :param normalize_observations: ``"running"`` (None, the recipe's), True or ``"bounds"``, False or ``"none"``;
        see :class:`~sb3_tocla.AC`
    :param scale_rewards: scale rewards by the running standard deviation of the discounted return
        (None: the recipe's True)
    :param bootstrap_time_limits: at a time-limit truncation, treat the end as terminal, V = 0 (False,
        the default, as stream AC(lambda) does with the time feature in the observation), or bootstrap
        from V(S_T) (True: better on 7 of the nine benchmark tasks without a time feature,
        docs/online_loop.md)
    :param stats_window_size: window size for the rollout logging, in episodes
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: the policy's arguments that differ from the recipe's
    :param verbose: verbosity level: 0 no output, 1 info messages, 2 debug messages
    :param seed: seed for the pseudo random generators
    :param device: device (cpu, cuda, ...) on which the code should be run
    :param _init_setup_model: whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}

    def __init__(
        self,
        policy: str | type[OnlineActorCriticPolicy] = "MlpPolicy",
        env: GymEnv | str | None = None,
        actor_learning_rate: float | Schedule | None = None,
        critic_learning_rate: float | Schedule | None = None,
        gamma: float = 0.99,
        td_lambda: float | None = None,
        entropy_coef: float | None = None,
        normalize_observations: bool | str | None = None,
        scale_rewards: bool | None = None,
        bootstrap_time_limits: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        optimizer_class = (policy_kwargs or {}).get("optimizer_class", ObGD) if isinstance(policy_kwargs, dict) else ObGD
        if not (isinstance(optimizer_class, type) and issubclass(optimizer_class, ObGD)):
            raise ValueError(
                "StreamAC's eligibility traces need the ObGD step: policy_kwargs optimizer_class must be ObGD (the "
                f"default; leave it out), got {optimizer_class!r} (AC with recipe='streaming' takes another optimiser, "
                "without traces)"
            )
        super().__init__(
            policy,
            env,
            actor_learning_rate,
            critic_learning_rate,
            gamma=gamma,
            normalize_observations=normalize_observations,
            bootstrap_time_limits=bootstrap_time_limits,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
            scale_rewards=scale_rewards,
            entropy_coef=entropy_coef,
            recipe="streaming",
        )
        self.td_lambda = self._setting("td_lambda", td_lambda)
        check_range("td_lambda", self.td_lambda, 0.0, 1.0)
        if self.env is not None and self.n_envs != 1:
            raise ValueError(f"StreamAC's traces follow one stream: env must be one env, got {self.n_envs} envs")
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        if not isinstance(self.policy.actor_optimizer, ObGD):
            raise ValueError(
                "StreamAC's eligibility traces need the ObGD step: policy_kwargs optimizer_class must be ObGD, "
                f"got {type(self.policy.actor_optimizer).__name__}"
            )

    @property
    def _trace_decay(self) -> float:  # type: ignore[override]
        return self.gamma * self.td_lambda

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        if self.n_envs != 1:
            raise ValueError(f"StreamAC's traces follow one stream: env must be one env, got {self.n_envs} envs")
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        if reset_num_timesteps:
            self._learner.episode_ended()  # type: ignore[union-attr]  # new episodes: no trace carries over
        return result

    def _train_log_extras(self) -> None:
        self.logger.record("train/td_lambda", self.td_lambda)
