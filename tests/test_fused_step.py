"""The compiled step (sb3_tocla/common/fused_step.py) against the Python loop: the same run, bit for bit."""

import io

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from run_state import assert_same, state
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from sb3_tocla import AC, CACLA, FAC, TOCLA, StreamAC
from sb3_tocla.common import fused_step, online
from sb3_tocla.common.fused_step import fused_unsupported_reason

ALGOS = [AC, CACLA, FAC, TOCLA, StreamAC]


def make(algo, env="Pendulum-v1", fused=True, seed=3, **kwargs):
    recipe = {} if algo is StreamAC else {"recipe": "streaming"}
    model = algo("MlpPolicy", make_vec_env(env, n_envs=1, seed=seed), seed=seed, **recipe, **kwargs)
    model.use_fused_step = fused
    return model


class Record(BaseCallback):
    """Every step's executed action and reward, as a callback sees them."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[tuple] = []

    def _on_step(self) -> bool:
        self.seen.append((self.locals["actions"].copy(), float(self.locals["rewards"][0])))
        return True


def run(model, parts, **learn_kwargs):
    record = Record()
    for steps in parts:
        model.learn(steps, callback=record, reset_num_timesteps=False, **learn_kwargs)
    return record.seen


@pytest.mark.parametrize("algo", ALGOS)
def test_compiled_step_is_the_python_loop_bit_for_bit(algo):
    # several learn() calls that end mid-episode (FAC's and TOCLA's states waiting), episode ends, logs
    runs = []
    for fused in (True, False):
        model = make(algo, fused=fused)
        model.set_logger(configure(None, []))
        seen = run(model, [450, 170, 380], log_interval=1)
        runs.append((seen, state(model)))
    (seen_a, state_a), (seen_b, state_b) = runs
    assert len(seen_a) == len(seen_b) == 1000
    for (action_a, reward_a), (action_b, reward_b) in zip(seen_a, seen_b, strict=True):
        np.testing.assert_array_equal(action_a, action_b)
        assert reward_a == reward_b
    assert_same(state_a, state_b)


@pytest.mark.parametrize("algo", [AC, TOCLA])
@pytest.mark.parametrize(
    "kwargs",
    [
        dict(bootstrap_time_limits=True),
        dict(normalize_observations="bounds", scale_rewards=False),
        dict(exploration_decay_per="episode", actor_learning_rate=lambda p: 0.5 + 0.5 * p),
        dict(policy_kwargs=dict(learn_std=False, squash_mean=True)),  # AC: the scheduled sigma, a tanh mean
    ],
)
def test_compiled_step_is_the_python_loop_with_other_settings(algo, kwargs):
    # Pendulum's time limit: bootstrapped from the terminal observation in the first case
    states = []
    for fused in (True, False):
        model = make(algo, fused=fused, **kwargs)
        run(model, [430, 200])
        states.append(state(model))
    assert_same(*states)


class Drift(gym.Env):
    """float64 observations of 5 dimensions, 3 actions, and episodes that end by termination or time limit."""

    observation_space = spaces.Box(-np.inf, np.inf, (5,), np.float64)
    action_space = spaces.Box(-2.0, 2.0, (3,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = self.np_random.normal(size=5)
        return self.x.copy(), {}

    def step(self, action):
        self.x = 0.95 * self.x + 0.1 * np.concatenate([action, action[:2]]) + 0.05 * self.np_random.normal(size=5)
        reward = -float(np.sum(self.x**2))
        return self.x.copy(), reward, bool(abs(self.x[0]) > 2.5), False, {}


def test_compiled_step_on_float64_observations_and_terminations():
    states = []
    for fused in (True, False):
        recipe = dict(recipe="streaming")
        env = make_vec_env(lambda: gym.wrappers.TimeLimit(Drift(), 60), n_envs=1, seed=5)
        model = TOCLA("MlpPolicy", env, seed=5, bootstrap_time_limits=True, **recipe)
        model.use_fused_step = fused
        run(model, [700, 150])
        states.append(state(model))
        assert model._episode_num > 5
    assert_same(*states)


def test_the_compiled_step_is_used_where_it_applies(monkeypatch):
    calls = []

    # the compiled step's two halves, each counted at every step that takes it
    def counted(half):
        original = getattr(fused_step.FusedStep, half)
        return lambda self, *args: calls.append(half) or original(self, *args)

    for half in ("act", "learn"):
        monkeypatch.setattr(fused_step.FusedStep, half, counted(half))
    make(TOCLA).learn(20)
    assert calls == ["act", "learn"] * 20
    # and where it does not: two envs, the paper's learner, autograd, variance scaling
    model = TOCLA("MlpPolicy", make_vec_env("Pendulum-v1", n_envs=2, seed=0), recipe="streaming", seed=0)
    model.learn(20)
    assert fused_unsupported_reason(model._step_state) == "more than one env"
    TOCLA("MlpPolicy", "Pendulum-v1", seed=0).learn(20)
    make(TOCLA, policy_kwargs=dict(fast_updates=False)).learn(20)
    make(CACLA, variance_scaled=True).learn(20)
    assert len(calls) == 40


def test_save_during_learn_writes_the_waiting_states():
    # a checkpoint taken mid-episode holds what the Python loop would have saved
    files = []

    class SaveAt(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps == 130:
                buffer = io.BytesIO()
                self.model.save(buffer)
                files.append(buffer)
            return True

    for fused in (True, False):
        model = make(TOCLA, fused=fused)
        model.learn(200, callback=SaveAt())
    loaded = []
    for buffer in files:
        buffer.seek(0)
        model = TOCLA.load(buffer, env=make_vec_env("Pendulum-v1", n_envs=1, seed=3))
        assert len(model._pending[0]) > 0
        loaded.append(state(model))
    assert_same(*loaded)


def test_compiled_step_reports_divergence_as_the_python_loop_does():
    messages = []
    for fused in (True, False):
        model = make(AC, fused=fused)
        with th.no_grad():
            model.policy.critic[0].weight[0, 0] = float("nan")
        with pytest.raises(online.DivergenceError) as error:
            model.learn(10)
        messages.append(str(error.value))
    assert messages[0] == messages[1]
    assert "The critic diverged at step 1" in messages[0]


def test_compiled_step_stopped_by_a_callback_then_continued():
    # learn() ends early mid-episode (the callback says stop); the next learn() goes on from the same state
    class StopAt(BaseCallback):
        def _on_step(self) -> bool:
            return self.num_timesteps != 77

    states = []
    for fused in (True, False):
        model = make(FAC, fused=fused)
        model.learn(200, callback=StopAt())
        assert model.num_timesteps == 77
        assert len(model._pending[0]) > 0  # the K-bounded return's states are waiting
        model.learn(100, reset_num_timesteps=False)
        states.append(state(model))
    assert_same(*states)
