"""SB3's callbacks, loggers, tensorboard and progress bar work as with SB3's own algorithms."""

import os

import numpy as np
import pytest
from conftest import ALGOS, SMALL_NET, MoveToTarget
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CheckpointCallback,
    EvalCallback,
    StopTrainingOnMaxEpisodes,
)
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor

from sb3_tocla import TOCLA


class Recorder(BaseCallback):
    def __init__(self, stop_at=None):
        super().__init__()
        self.calls = {"training_start": 0, "rollout_start": 0, "rollout_end": 0, "step": 0, "training_end": 0}
        self.stop_at = stop_at
        self.seen = []

    def _on_training_start(self):
        self.calls["training_start"] += 1

    def _on_rollout_start(self):
        self.calls["rollout_start"] += 1

    def _on_rollout_end(self):
        self.calls["rollout_end"] += 1

    def _on_step(self):
        self.calls["step"] += 1
        for name in ("actions", "new_obs", "rewards", "dones", "infos"):
            assert name in self.locals, name
        self.seen.append((self.locals["actions"].copy(), self.locals["rewards"].copy(), self.num_timesteps))
        return self.stop_at is None or self.calls["step"] < self.stop_at

    def _on_training_end(self):
        self.calls["training_end"] += 1


@pytest.mark.parametrize("algo", ALGOS)
def test_callback_hooks(algo):
    model = algo("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=SMALL_NET)
    recorder = Recorder()
    model.learn(25, callback=recorder)
    assert recorder.calls == {"training_start": 1, "rollout_start": 25, "rollout_end": 25, "step": 25, "training_end": 1}
    actions, _, steps = zip(*recorder.seen, strict=True)
    assert list(steps) == list(range(1, 26))
    assert all(a.shape == (1, 1) and np.all(np.abs(a) <= 1) for a in actions)


def test_callback_returning_false_stops():
    model = TOCLA("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=SMALL_NET)
    recorder = Recorder(stop_at=7)
    model.learn(1000, callback=recorder)
    assert model.num_timesteps == 7 and recorder.calls["training_end"] == 1


@pytest.mark.parametrize("algo", ALGOS)
def test_stop_on_max_episodes(algo):
    model = algo("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=SMALL_NET)
    model.learn(10_000, callback=StopTrainingOnMaxEpisodes(max_episodes=3))
    assert model.num_timesteps == 30 and model._episode_num == 3


def test_eval_and_checkpoint_callbacks(tmp_path):
    model = TOCLA("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=SMALL_NET)
    eval_cb = EvalCallback(Monitor(MoveToTarget()), n_eval_episodes=3, eval_freq=20, log_path=str(tmp_path), warn=False)
    ckpt = CheckpointCallback(save_freq=25, save_path=str(tmp_path / "ckpt"), name_prefix="tocla")
    model.learn(50, callback=[eval_cb, ckpt])
    results = np.load(tmp_path / "evaluations.npz")
    assert list(results["timesteps"]) == [20, 40]
    assert sorted(os.listdir(tmp_path / "ckpt")) == ["tocla_25_steps.zip", "tocla_50_steps.zip"]
    TOCLA.load(tmp_path / "ckpt" / "tocla_50_steps.zip")


@pytest.mark.parametrize("algo", ALGOS)
def test_logger_keys(algo, tmp_path):
    model = algo("MlpPolicy", MoveToTarget(), critic_learning_rate=1e-2, seed=0, policy_kwargs=SMALL_NET)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(200, log_interval=2)
    import pandas as pd

    log = pd.read_csv(tmp_path / "progress.csv")
    assert len(log) == 10  # 20 episodes, a dump every 2
    keys = {
        "rollout/ep_rew_mean",
        "rollout/ep_len_mean",
        "time/fps",
        "time/episodes",
        "train/critic_loss",
        "train/actor_loss",
        "train/td_error",
        "train/exploration_std",
    }
    if algo.__name__ in ("CACLA", "TOCLA"):
        keys.add("train/actor_update_fraction")
    if algo.__name__ in ("FAC", "TOCLA"):
        keys.add("train/return_horizon")
    assert keys <= set(log.columns), keys - set(log.columns)
    assert list(log["time/episodes"]) == list(range(2, 21, 2))
    assert log["rollout/ep_len_mean"].iloc[-1] == 10
    assert np.isfinite(log["train/critic_loss"]).all()


def test_tensorboard_and_progress_bar(tmp_path):
    model = TOCLA("MlpPolicy", MoveToTarget(), tensorboard_log=str(tmp_path), seed=0, policy_kwargs=SMALL_NET)
    model.learn(40, progress_bar=True, log_interval=1)
    (run,) = os.listdir(tmp_path)
    assert run == "TOCLA_1"
    assert any(f.startswith("events.out.tfevents") for f in os.listdir(tmp_path / run))
