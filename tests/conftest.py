"""Small environments the tests learn on, and shared fixtures."""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
from pathlib import Path


def _numba_cache_by_sources() -> None:
    """
    Keep the tests' numba cache in a folder named after the sources of ``sb3_tocla/common``.

    numba's cache sees a change of a kernel's own file only, not of a file it calls (the compiled
    step calls the recipe's kernels): a cache named after all the sources is never stale. Set
    before numba is imported; the subprocesses the tests start inherit it. A ``NUMBA_CACHE_DIR``
    of one's own is left alone.
    """
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    root = Path(__file__).resolve().parents[1]
    sources = sorted((root / "sb3_tocla" / "common").glob("*.py"))
    digest = hashlib.sha256(b"".join(path.read_bytes() for path in sources)).hexdigest()[:12]
    caches = root / ".numba_cache"
    for old in caches.glob("*"):  # the caches of other sources
        if old.name != digest:
            shutil.rmtree(old, ignore_errors=True)
    os.environ["NUMBA_CACHE_DIR"] = str(caches / digest)


_numba_cache_by_sources()

import gymnasium as gym  # noqa: E402 (after the cache is chosen)
import numpy as np  # noqa: E402 (after the cache is chosen)
import pytest  # noqa: E402 (after the cache is chosen)
import torch as th  # noqa: E402 (after the cache is chosen)
from gymnasium import spaces  # noqa: E402 (after the cache is chosen)

from sb3_tocla import AC, CACLA, FAC, TOCLA  # noqa: E402 (after the cache is chosen)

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
