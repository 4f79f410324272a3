"""Live sessions (sb3_tocla/common/live.py): a loop the user owns learns what learn() learns, and bad use is refused."""

import copy
import importlib.util
import io
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from run_state import assert_same, state
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import KVWriter, Logger

from sb3_tocla import AC, CACLA, FAC, TOCLA, DivergenceError, StreamAC
from sb3_tocla.common.live import SpacesEnv

NET = dict(net_arch=[24, 24])


class Drift(gym.Env):
    """float64 observations, float32 actions, episodes that end by termination or at the time limit (TimeLimit)."""

    observation_space = spaces.Box(-np.inf, np.inf, (4,), np.float64)
    action_space = spaces.Box(-2.0, 2.0, (2,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = self.np_random.normal(size=4)
        return self.x.copy(), {}

    def step(self, action):
        self.x = 0.95 * self.x + 0.1 * np.concatenate([action, action]) + 0.3 * self.np_random.normal(size=4)
        return self.x.copy(), -float(np.sum(self.x**2)), bool(abs(self.x[0]) > 2.0), False, {}


def drift(max_steps: int = 25) -> gym.Env:
    return gym.wrappers.TimeLimit(Drift(), max_steps)


def make(algo, recipe, seed=4, env=None, **kwargs):
    settings = {} if algo is StreamAC or not recipe else {"recipe": "streaming"}
    return algo("MlpPolicy", env if env is not None else drift(), seed=seed, policy_kwargs=NET, **settings, **kwargs)


class Count(BaseCallback):
    """Counts the steps and the episode ends a callback sees; stops the loop after ``stop_at`` steps."""

    def __init__(self, stop_at: int | None = None) -> None:
        super().__init__()
        self.steps, self.ends, self.stop_at, self.started, self.ended = 0, 0, stop_at, 0, 0

    def _on_training_start(self) -> None:
        self.started += 1

    def _on_training_end(self) -> None:
        self.ended += 1

    def _on_step(self) -> bool:
        self.steps += 1
        self.ends += int(self.locals["dones"][0])
        return self.stop_at is None or self.steps < self.stop_at


def by_hand(model, steps, seed=4, env=None, session_kwargs=None, between=None):
    """Drive ``env`` (a fresh Drift) by hand through a session of ``steps`` steps, as learn() would; episode counts."""
    env = env if env is not None else drift()
    ends = {"terminated": 0, "truncated": 0}
    with model.live(total_timesteps=steps, **(session_kwargs or {})) as session:
        obs, _ = env.reset(seed=seed)
        session.reset(obs)
        while session.running:
            if between is not None:
                between(session, obs)
            action = session.act(obs)
            obs, reward, terminated, truncated, info = env.step(action)
            truncated = truncated and not terminated
            session.observe(reward, obs, terminated, truncated, info)
            if terminated or truncated:
                ends["terminated" if terminated else "truncated"] += 1
                obs, _ = env.reset()
                session.reset(obs)
    return ends


CASES = [
    (AC, False),
    (CACLA, False),
    (FAC, False),
    (TOCLA, False),
    (AC, True),
    (CACLA, True),
    (FAC, True),
    (TOCLA, True),
    (StreamAC, True),
]


@pytest.mark.parametrize(("algo", "recipe"), CASES, ids=[f"{a.__name__}-{'recipe' if r else 'paper'}" for a, r in CASES])
def test_a_loop_driven_by_hand_learns_what_learn_learns_bit_for_bit(algo, recipe):
    steps = 400
    reference = make(algo, recipe)
    reference.learn(steps)
    model = make(algo, recipe)
    ends = by_hand(model, steps)
    assert ends["terminated"] > 2 and ends["truncated"] > 2  # both kinds of episode end were learned from
    assert model.num_timesteps == steps and model._episode_num == reference._episode_num
    assert_same(state(reference), state(model))


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(bootstrap_time_limits=True),  # the terminal observation of a time limit's end is bootstrapped
        dict(actor_learning_rate=lambda p: 0.5 * p + 0.5, exploration_decay_per="step"),  # the schedules
        dict(normalize_observations="running", scale_rewards=True),  # the running statistics
    ],
)
@pytest.mark.parametrize("recipe", [False, True], ids=["paper", "recipe"])
def test_the_same_numbers_with_the_schedules_and_the_statistics(kwargs, recipe):
    if recipe and "actor_learning_rate" in kwargs:
        kwargs = dict(kwargs, actor_learning_rate=lambda p: 0.5 * p + 0.5)  # ObGD's step size, scheduled
    reference = make(TOCLA, recipe, **kwargs)
    reference.learn(300)
    model = make(TOCLA, recipe, **kwargs)
    by_hand(model, 300)
    assert_same(state(reference), state(model))


def test_the_python_step_too():
    # the recipe without the compiled step: the Python engine behind the session
    reference, model = make(TOCLA, True), make(TOCLA, True)
    reference.use_fused_step = model.use_fused_step = False
    reference.learn(250)
    by_hand(model, 250)
    assert_same(state(reference), state(model))


def test_deterministic_actions_in_the_loop_change_nothing():
    reference = make(FAC, True)
    reference.learn(300)
    model = make(FAC, True)
    chosen = []

    def evaluate(session, obs):
        action = session.act(obs, deterministic=True)
        chosen.append(action)
        np.testing.assert_array_equal(action, model.predict(obs, deterministic=True)[0])

    by_hand(model, 300, between=evaluate)
    assert len(chosen) == 300 and chosen[0].shape == (2,)
    assert_same(state(reference), state(model))


def steps_of(session, env, obs, steps):
    """``steps`` steps of a session on ``env`` from ``obs``, resetting at episode ends; the last observation."""
    for _ in range(steps):
        action = session.act(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        truncated = truncated and not terminated
        session.observe(reward, obs, terminated, truncated, info)
        if terminated or truncated:
            obs, _ = env.reset()
            session.reset(obs)
    return obs


@pytest.mark.parametrize("recipe", [False, True], ids=["paper", "recipe"])
def test_save_in_the_middle_of_an_episode_then_load_and_go_on(tmp_path, recipe):
    # a session of 230 steps, saved at step 130 in the middle of an episode; the file loaded (with no env)
    # goes on for the other 100 steps in a session of its own, on a copy of the env as it was then
    whole = make(TOCLA, recipe)
    env = drift()
    obs, _ = env.reset(seed=4)
    with whole.live() as session:
        session.reset(obs)
        obs = steps_of(session, env, obs, 130)
        whole.save(tmp_path / "model.zip")  # the compiled step's state written back first
        assert session._stage == "ready" and whole._pending[0]  # mid-episode (TOCLA's states waiting)
        env_then, obs_then = copy.deepcopy(env), obs.copy()
        steps_of(session, env, obs, 100)
    loaded = TOCLA.load(tmp_path / "model.zip")
    with loaded.live(reset_num_timesteps=False) as session:
        steps_of(session, env_then, obs_then, 100)  # act() first: the episode in progress goes on
    assert loaded.num_timesteps == whole.num_timesteps == 230
    whole_state, loaded_state = state(whole), state(loaded)
    assert_same(whole_state, loaded_state)


class Records(KVWriter):
    """The key-values of every dump."""

    def __init__(self) -> None:
        self.dumps: list[dict] = []

    def write(self, key_values, key_excluded, step=0):
        self.dumps.append({key: value for key, value in key_values.items() if not key.startswith("time/")})

    def close(self) -> None:
        pass


@pytest.mark.parametrize("recipe", [False, True], ids=["paper", "recipe"])
def test_the_logs_and_the_callbacks_are_learn_s(recipe):
    runs = []
    for drive in ("learn", "by hand"):
        model = make(AC, recipe)
        records = Records()
        model.set_logger(Logger(None, [records]))
        callback = Count()
        if drive == "learn":
            model.learn(300, callback=callback, log_interval=2)
        else:
            by_hand(model, 300, session_kwargs=dict(callback=callback, log_interval=2))
        runs.append((records.dumps, callback))
    (dumps_a, callback_a), (dumps_b, callback_b) = runs
    assert len(dumps_a) > 3 and dumps_a == dumps_b  # rollout/ep_rew_mean and train/ among them
    assert "rollout/ep_rew_mean" in dumps_b[-1] and "train/critic_loss" in dumps_b[-1]
    assert (callback_b.steps, callback_b.ends, callback_b.started, callback_b.ended) == (
        callback_a.steps,
        callback_a.ends,
        1,
        1,
    )
    assert callback_b.steps == 300


def test_a_callback_s_false_stops_the_session_and_keeps_what_it_learned():
    model = make(TOCLA, True)
    env = drift()
    obs, _ = env.reset(seed=4)
    session = model.live(callback=Count(stop_at=40))
    session.reset(obs)
    going = True
    while going:
        action = session.act(obs)
        obs, reward, terminated, truncated, _ = env.step(action)
        going = session.observe(reward, obs, terminated, truncated and not terminated)
        if going and (terminated or truncated):
            obs, _ = env.reset()
            going = session.reset(obs)
    assert not session.running and model.num_timesteps == 40
    with pytest.raises(RuntimeError, match=r"stopped at step 40 .a callback returned False.*reset_num_timesteps=False"):
        session.act(obs)
    session.close()
    # the same 40 steps by learn(), then both go on: nothing was lost by the stop
    reference = make(TOCLA, True)
    reference.learn(40)
    assert_same(state(reference), {**state(model), "last_obs": state(reference)["last_obs"]})


def test_total_timesteps_end_a_session_and_another_goes_on():
    model = make(CACLA, True)
    reference = make(CACLA, True)
    reference.learn(120)
    reference.learn(80, reset_num_timesteps=False)
    env = drift()
    obs, _ = env.reset(seed=4)
    with model.live(total_timesteps=120) as session:
        session.reset(obs)
        while session.running:
            obs = steps_of(session, env, obs, 1)
    assert model.num_timesteps == 120 and not session.running
    with model.live(total_timesteps=80, reset_num_timesteps=False) as session:
        while session.running:
            obs = steps_of(session, env, obs, 1)
    assert model.num_timesteps == 200
    assert_same(state(reference), state(model))


def test_a_model_of_spaces_only_and_a_loaded_model_learn_in_a_session(tmp_path):
    env = drift()
    model = TOCLA("MlpPolicy", SpacesEnv(env.observation_space, env.action_space), seed=4, policy_kwargs=NET)
    reference = make(TOCLA, False)
    reference.learn(200)
    by_hand(model, 200)
    assert_same(state(reference), state(model))
    with pytest.raises(RuntimeError, match=r"SpacesEnv holds only the spaces.*model.live"):
        model.learn(10)


def test_the_model_s_own_env_is_left_alone():
    # a session does not reset (or step) the env the model was made with: the user may be driving it
    env = drift()
    model = TOCLA("MlpPolicy", env, seed=4, policy_kwargs=NET)
    obs, _ = env.reset(seed=9)
    x = env.unwrapped.x.copy()
    with model.live() as session:
        session.reset(obs)
        action = session.act(obs)
        np.testing.assert_array_equal(env.unwrapped.x, x)
        obs, reward, terminated, truncated, _ = env.step(action)
        session.observe(reward, obs, terminated, truncated)
    assert model.num_timesteps == 1


def started(algo=TOCLA, recipe=True):
    model = make(algo, recipe)
    env = drift()
    obs, _ = env.reset(seed=4)
    session = model.live()
    session.reset(obs)
    return model, session, env, obs


def test_calls_out_of_order_are_refused_saying_what_to_do():
    model, session, env, obs = started()
    with pytest.raises(RuntimeError, match=r"observe\(\): no action waits.*act\(obs\) first"):
        session.observe(0.0, obs)
    action = session.act(obs)
    with pytest.raises(RuntimeError, match=r"act\(\): the last action has not been observed.*observe\(\)"):
        session.act(obs)
    with pytest.raises(RuntimeError, match=r"reset\(\): the last action has not been observed"):
        session.reset(obs)
    obs, reward, _, _, _ = env.step(action)
    session.observe(reward, obs)
    with pytest.raises(RuntimeError, match=r"reset\(\): the episode is in progress.*truncated=True"):
        session.reset(obs)
    session.act(obs)
    session.observe(reward, obs, terminated=True)
    with pytest.raises(RuntimeError, match=r"act\(\): the episode has ended.*reset\(obs\)"):
        session.act(obs)
    with pytest.raises(RuntimeError, match=r"inside learn.. or has a live session open"):
        model.live()
    with pytest.raises(RuntimeError, match="has a live session open: close it before learn"):
        model.learn(10)
    session.close()
    assert model.num_timesteps == 2  # the ended episode's last step learned at close()
    with pytest.raises(RuntimeError, match="the session is closed"):
        session.act(obs)
    fresh = make(TOCLA, True).live()
    with pytest.raises(RuntimeError, match=r"no episode is in progress: start one with reset\(obs\)"):
        fresh.act(obs)


def test_bad_values_are_refused_naming_them_and_nothing_is_lost():
    # every refused call is made between the steps of a run; the run is still learn()'s, bit for bit
    reference = make(TOCLA, True)
    reference.learn(150)
    model = make(TOCLA, True)
    refused = []

    def bad_calls(session, obs):
        for call, match in [
            (lambda: session.act(obs[:3]), r"act\(\): obs must have the observation space's shape \(4,\), got shape \(3,\)"),
            (lambda: session.act(np.array(["a"] * 4)), r"act\(\): obs must hold real numbers, got dtype <U1"),
            (lambda: session.act(np.full(4, np.nan)), r"act\(\): obs is not finite at step \d+"),
        ]:
            with pytest.raises(ValueError, match=match):
                call()
            refused.append(match)

    env = drift()

    class Checked(gym.Wrapper):
        """Each step first offers the session bad outcomes (refused), then the env's own."""

        session = None

        def step(self, action):
            outcome = self.env.step(action)
            obs, reward, _, _, _ = outcome
            s = self.session
            for args, match in [
                ((math.nan, obs), "reward is not finite"),
                ((1e39, obs), r"reward is beyond float32's range \(VecEnv rewards are float32\) at step \d+: 1e\+39"),
                (("much", obs), "reward must be a number, got 'much'"),
                ((reward, obs[None]), r"next_obs must have the observation space's shape \(4,\), got shape \(1, 4\)"),
                ((reward, np.full(4, np.inf)), "next_obs is not finite"),
                ((reward, obs, True, True), "terminated and truncated are both True.*truncated=False"),
            ]:
                with pytest.raises(ValueError, match=match):
                    s.observe(*args)
                refused.append(match)
            return outcome

    wrapped = Checked(env)

    def between(session, obs):
        wrapped.session = session
        bad_calls(session, obs)

    by_hand(model, 150, env=wrapped, between=between)
    assert len(refused) == 150 * 9
    assert_same(state(reference), state(model))


def test_a_session_needs_one_env_and_total_timesteps_for_a_schedule():
    model = TOCLA("MlpPolicy", make_vec_env(drift, n_envs=2), policy_kwargs=NET)
    with pytest.raises(ValueError, match=r"a live session drives one system: the model has 2 envs.*SpacesEnv"):
        model.live()
    model = make(TOCLA, False, actor_learning_rate=lambda p: 1e-3 * p)
    with pytest.raises(ValueError, match=r"actor_learning_rate is a schedule.*total_timesteps"):
        model.live()
    for bad in (0, -5, 2.5):
        with pytest.raises(ValueError, match="total_timesteps must be a positive int or None"):
            make(TOCLA, False).live(total_timesteps=bad)
    with pytest.raises(ValueError, match="log_interval must be a positive int or None"):
        make(TOCLA, False).live(log_interval=0)


def test_a_session_inside_learn_is_refused():
    class OpenSession(BaseCallback):
        def _on_step(self) -> bool:
            with pytest.raises(RuntimeError, match=r"inside learn.. or has a live session open"):
                self.model.live()
            return False

    make(TOCLA, True).learn(5, callback=OpenSession())


def test_a_divergence_closes_the_session_with_what_was_learned_written_back():
    model, session, env, obs = started(AC, True)
    for _ in range(5):
        action = session.act(obs)
        obs, reward, _, _, _ = env.step(action)
        session.observe(reward, obs)
    with th.no_grad():
        for parameter in model.policy.critic.parameters():
            parameter.fill_(np.inf)
    session.act(obs)
    with pytest.raises(DivergenceError, match="The critic diverged at step 6"):
        session.observe(0.0, obs)
    assert not session.running and model._engine is None and model._live_session is None
    model.save(io.BytesIO())  # the model is whole


def test_the_fixed_rate_example_runs_saves_and_resumes(tmp_path):
    spec = importlib.util.spec_from_file_location("live_control", Path(__file__).parents[1] / "examples" / "live_control.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    path = str(tmp_path / "live.zip")
    first = example.main(["--env", "Pendulum-v1", "--hz", "200", "--seconds", "1.5", "--save", path])
    assert first["ticks"] > 20 and first["steps_learned"] == first["ticks"] + 1  # and the first tick, untimed
    assert first["act_observe_median_us"] > 0 and first["late_ticks"] <= first["ticks"]
    again = example.main(["--env", "Pendulum-v1", "--hz", "200", "--seconds", "1", "--save", path, "--resume", path])
    assert again["steps_learned"] == first["steps_learned"] + again["ticks"] + 1


def test_a_session_writes_tensorboard_logs(tmp_path):
    model = make(CACLA, True, tensorboard_log=str(tmp_path))
    by_hand(model, 120, session_kwargs=dict(log_interval=1, tb_log_name="live"))
    events = list((tmp_path / "live_1").glob("events.out.tfevents.*"))
    assert events and events[0].stat().st_size > 0
