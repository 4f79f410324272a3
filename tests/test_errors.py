"""Bad input gets a clear error naming the parameter; a diverging network stops training."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import ALGOS, SMALL_NET, MoveToTarget

from sb3_tocla import CACLA, FAC, TOCLA, DivergenceError
from sb3_tocla.ac import AC


@pytest.mark.parametrize("algo", ALGOS)
def test_discrete_action_space_refused(algo):
    with pytest.raises(ValueError, match="continuous action space"):
        algo("MlpPolicy", "CartPole-v1")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(gamma=1.5), "gamma"),
        (dict(gamma=-0.1), "gamma"),
        (dict(actor_learning_rate=0.0), "actor_learning_rate"),
        (dict(critic_learning_rate=-1e-3), "critic_learning_rate"),
        (dict(actor_learning_rate=lambda _: -1.0), "actor_learning_rate"),
        (dict(exploration_std=0.0), "exploration_std"),
        (dict(exploration_std_min=-1.0), "exploration_std_min"),
        (dict(exploration_decay=0.0), "exploration_decay"),
        (dict(exploration_decay=1.5), "exploration_decay"),
        (dict(policy="CnnPolicy"), "only 'MlpPolicy'"),
        (dict(policy="TD3Policy"), "policy must be one of"),
        (dict(policy=th.nn.Linear), "policy must be"),
        (dict(actor_learning_rate=float("inf")), "actor_learning_rate"),
        (dict(critic_learning_rate=True), "critic_learning_rate"),
        (dict(critic_learning_rate="1e-3"), "critic_learning_rate"),
        (dict(gamma=True), "gamma"),
        (dict(gamma=float("nan")), "gamma"),
        (dict(exploration_std=float("inf")), "exploration_std"),
        (dict(exploration_std=float("nan")), "exploration_std"),
        (dict(exploration_std_min=0.5, exploration_std=0.2), "exploration_std_min must be at most exploration_std"),
        (dict(exploration_std_min=float("inf")), "exploration_std_min"),
        (dict(exploration_decay="0.9"), "exploration_decay"),
        (dict(normalize_observations="yes"), "normalize_observations"),
        (dict(normalize_observations=1), "normalize_observations"),
        (dict(bootstrap_time_limits=1), "bootstrap_time_limits"),
        (dict(stats_window_size=0), "stats_window_size"),
        (dict(stats_window_size=2.5), "stats_window_size"),
        (dict(verbose=-1), "verbose"),
        (dict(verbose="1"), "verbose"),
        (dict(seed=-3), "seed"),
        (dict(seed=1.5), "seed"),
        (dict(tensorboard_log=3), "tensorboard_log"),
        (dict(policy_kwargs=[("net_arch", [8])]), "policy_kwargs"),
        (dict(policy_kwargs=dict(net_arch=[0])), "net_arch"),
        (dict(policy_kwargs=dict(net_arch=[-5])), "net_arch"),
        (dict(policy_kwargs=dict(net_arch=[8.5])), "net_arch"),
        (dict(policy_kwargs=dict(net_arch="64,64")), "net_arch"),
        (dict(policy_kwargs=dict(net_arch=dict(pi=[8], vf=[0]))), "net_arch"),
        (dict(policy_kwargs=dict(net_arch=dict(pi=[8], qf=[8]))), "net_arch"),
        (dict(policy_kwargs=dict(activation_fn="relu")), "activation_fn"),
        (dict(policy_kwargs=dict(activation_fn=th.relu)), "activation_fn"),
        (dict(policy_kwargs=dict(optimizer_class="Adam")), "optimizer_class"),
        (dict(policy_kwargs=dict(optimizer_kwargs=[0.01])), "optimizer_kwargs"),
        (dict(policy_kwargs=dict(fast_updates="no")), "fast_updates"),
    ],
)
@pytest.mark.parametrize("algo", ALGOS)
def test_bad_common_parameters(algo, kwargs, match):
    kwargs = {"policy": "MlpPolicy", **kwargs}
    with pytest.raises(ValueError, match=match):
        algo(env=MoveToTarget(), **kwargs)


@pytest.mark.parametrize("algo", [FAC, TOCLA])
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(td_lambda=1.2), "td_lambda"),
        (dict(td_lambda=-0.5), "td_lambda"),
        (dict(return_horizon=0), "return_horizon"),
        (dict(td_lambda=0.0, return_horizon=4), "return_horizon"),
        (dict(horizon_eta=0.0), "horizon_eta"),
        (dict(horizon_eta=1.0), "horizon_eta"),
        # refused even where K is given and the value would not be used
        (dict(return_horizon=5, horizon_eta=7.0), "horizon_eta"),
        (dict(return_horizon=True), "return_horizon"),
        (dict(return_horizon=2.0), "return_horizon"),
        (dict(td_lambda=True), "td_lambda"),
        (dict(max_return_horizon=0), "max_return_horizon"),
        (dict(max_return_horizon=True), "max_return_horizon"),
    ],
)
def test_bad_forward_td_parameters(algo, kwargs, match):
    with pytest.raises(ValueError, match=match):
        algo("MlpPolicy", MoveToTarget(), **kwargs)


@pytest.mark.parametrize("space", [
    gym.spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32),
    gym.spaces.Box(np.array([-1.0, -np.inf], dtype=np.float32), np.ones(2, dtype=np.float32)),
    gym.spaces.Box(np.array([[-1.0, -np.inf]], dtype=np.float32), np.ones((1, 2), dtype=np.float32)),
])  # fmt: skip
def test_unbounded_action_space_refused(space):
    env = MoveToTarget()
    env.action_space = space
    # SB3's BaseAlgorithm refuses infinite bounds first (an AssertionError), ours the rest
    with pytest.raises((ValueError, AssertionError), match="finite"):
        TOCLA("MlpPolicy", env)


def test_image_observation_refused():
    env = MoveToTarget()
    env.observation_space = gym.spaces.Box(0, 255, shape=(4, 4, 3), dtype=np.uint8)
    with pytest.raises(ValueError, match=r"flat Box observation space \(shape \(n,\), any n\)"):
        AC("MlpPolicy", env)


@pytest.mark.parametrize("network", ["critic", "actor"])
def test_divergence_names_network_and_step(network):
    model = TOCLA("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=SMALL_NET)
    model.learn(20)
    with th.no_grad():
        getattr(model.policy, network)[0].weight.fill_(float("nan"))
    with pytest.raises(DivergenceError, match=rf"The {network} diverged at step 21"):
        model.learn(10, reset_num_timesteps=False)


@pytest.mark.parametrize("algo", [CACLA, TOCLA])
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(variance_scaled="yes"), "variance_scaled"),
        (dict(actor_update="replay"), "actor_update"),
        (dict(actor_update="episode_replay", variance_scaled=True), "variance_scaled"),
        (dict(replay_buffer_size=0), "replay_buffer_size"),
        (dict(replay_gradient_steps=True), "replay_gradient_steps"),
        (dict(replay_batch_size=1.5), "replay_batch_size"),
        (dict(replay_max_grad_norm=0.0), "replay_max_grad_norm"),
        (dict(replay_max_grad_norm=float("inf")), "replay_max_grad_norm"),
    ],
)
def test_bad_cacla_actor_parameters(algo, kwargs, match):
    with pytest.raises(ValueError, match=match):
        algo("MlpPolicy", MoveToTarget(), **kwargs)


def test_bad_critic_update_refused():
    with pytest.raises(ValueError, match="critic_update"):
        CACLA("MlpPolicy", MoveToTarget(), critic_update="offline")


def test_bad_device_named():
    with pytest.raises(RuntimeError, match="banana"):
        TOCLA("MlpPolicy", MoveToTarget(), device="banana")


class NonFinite(MoveToTarget):
    """MoveToTarget whose observation or reward becomes NaN or inf at one step (or at the reset)."""

    def __init__(self, field: str, at: int, value: float = float("nan")):
        super().__init__()
        self.field, self.at, self.value, self.steps = field, at, value, 0

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed)
        if self.field == "first observation":
            obs[0] = self.value
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        self.steps += 1
        if self.steps == self.at:
            if self.field == "observation":
                obs[0] = self.value
            elif self.field == "reward":
                reward = self.value
        return obs, reward, terminated, truncated, info


@pytest.mark.parametrize(
    "field, at, value",
    [("observation", 7, float("nan")), ("reward", 13, float("inf")), ("first observation", 0, float("nan"))],
)
def test_non_finite_env_output_is_blamed_on_the_env(field, at, value):
    model = TOCLA("MlpPolicy", NonFinite(field, at, value), seed=0, policy_kwargs=SMALL_NET)
    step = "at step 0" if field == "first observation" else f"at step {at}"
    with pytest.raises(
        ValueError, match=rf"The environment NonFinite \(env 0 of 1\) returned a {field} that is not finite {step}"
    ):
        model.learn(50)


def test_non_finite_terminal_observation_is_blamed_on_the_env():
    class BadTerminal(MoveToTarget):
        def step(self, action):
            obs, reward, terminated, truncated, info = super().step(action)
            if truncated:
                obs = np.array([float("nan")], dtype=np.float32)
            return obs, reward, terminated, truncated, info

    model = TOCLA("MlpPolicy", BadTerminal(), seed=0, bootstrap_time_limits=True, policy_kwargs=SMALL_NET)
    with pytest.raises(ValueError, match="returned a terminal observation that is not finite at step 10"):
        model.learn(50)
