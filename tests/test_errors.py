"""Bad input gets a clear error naming the parameter; a diverging network stops training."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import ALGOS, SMALL_NET, MoveToTarget

from sb3_tocla import FAC, TOCLA, DivergenceError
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
        (dict(policy="CnnPolicy"), "policy must be one of"),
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
        (dict(max_return_horizon=0), "max_return_horizon"),
    ],
)
def test_bad_forward_td_parameters(algo, kwargs, match):
    with pytest.raises(ValueError, match=match):
        algo("MlpPolicy", MoveToTarget(), **kwargs)


@pytest.mark.parametrize("space", [
    gym.spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32),
    gym.spaces.Box(np.array([-1.0, -np.inf], dtype=np.float32), np.ones(2, dtype=np.float32)),
    gym.spaces.Box(-1.0, 1.0, shape=(2, 3), dtype=np.float32),
])  # fmt: skip
def test_unbounded_or_multidimensional_action_space_refused(space):
    env = MoveToTarget()
    env.action_space = space
    # SB3's BaseAlgorithm refuses infinite bounds first (an AssertionError), ours the rest
    with pytest.raises((ValueError, AssertionError), match="finite"):
        TOCLA("MlpPolicy", env)


def test_image_observation_refused():
    env = MoveToTarget()
    env.observation_space = gym.spaces.Box(0, 255, shape=(4, 4, 3), dtype=np.uint8)
    with pytest.raises(ValueError, match="one-dimensional Box observation space"):
        AC("MlpPolicy", env)


@pytest.mark.parametrize("network", ["critic", "actor"])
def test_divergence_names_network_and_step(network):
    model = TOCLA("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=SMALL_NET)
    model.learn(20)
    with th.no_grad():
        getattr(model.policy, network)[0].weight.fill_(float("nan"))
    with pytest.raises(DivergenceError, match=rf"The {network} diverged at step 21"):
        model.learn(10, reset_num_timesteps=False)
