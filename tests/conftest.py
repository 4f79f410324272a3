"""Small environments the tests learn on, and shared fixtures."""

from __future__ import annotations

import signal

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_tocla import AC, CACLA, FAC, TOCLA

ALGOS = [AC, CACLA, FAC, TOCLA]
SMALL_NET = dict(net_arch=[32, 32])


@pytest.fixture(autouse=True)
def one_thread():
    threads = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(threads)


class MoveToTarget(gym.Env):
    """
    One-dimensional "move to the target": the position x starts uniformly in [-1, 1], each action
    a in [-1, 1] moves it by 0.25 a, the reward is -|x'| and the episode is truncated after 10 steps.
    Moving to 0 at full speed and staying there gives about -0.6 on average; doing nothing about -5.
    """

    def __init__(self, dtype=np.float32, max_steps: int = 10):
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=dtype)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=dtype)
        self.max_steps = max_steps
        self.dtype = dtype

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = self.np_random.uniform(-1.0, 1.0)
        self.t = 0
        return np.array([self.x], dtype=self.dtype), {}

    def step(self, action):
        self.x = float(np.clip(self.x + 0.25 * float(np.asarray(action).ravel()[0]), -1.0, 1.0))
        self.t += 1
        return np.array([self.x], dtype=self.dtype), -abs(self.x), False, self.t >= self.max_steps, {}


class ConstantReward(gym.Env):
    """Reward 1 every step, never terminates: only a time limit (truncation) ends an episode."""

    def __init__(self, max_steps: int = 20):
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.max_steps = max_steps

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        return np.zeros(1, dtype=np.float32), 1.0, False, self.t >= self.max_steps, {}


# an env id that spawned worker processes know too: gymnasium.make("conftest:TuningMoveToTarget-v0")
# imports this module, which registers it
if "TuningMoveToTarget-v0" not in gym.registry:
    gym.register("TuningMoveToTarget-v0", entry_point=MoveToTarget)


def sigint_by_default() -> None:
    """
    ``preexec_fn`` of a child that a test stops with SIGINT: the default disposition, as under a
    terminal. A shell without job control starts background commands (a CI runner's, for one) with
    SIGINT ignored, the children inherit that, and Python then installs no KeyboardInterrupt handler.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture
def keyboard_interrupt_on_sigint():
    """SIGINT raises KeyboardInterrupt in this process during the test, even where it was started with SIGINT ignored."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)
