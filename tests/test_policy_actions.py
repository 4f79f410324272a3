"""The policy-actions script: where a saved policy's actions lie in the action box."""

import importlib.util
import json
from collections import OrderedDict
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from sb3_contrib.common.wrappers import TimeFeatureWrapper

from sb3_tocla import TOCLA

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "policy_actions.py"
_SPEC = importlib.util.spec_from_file_location("policy_actions", _PATH)
policy_actions = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(policy_actions)


def test_the_figures_tell_actions_at_a_bound_from_actions_inside():
    low, high = np.array([-1.0, -2.0]), np.array([1.0, 2.0])
    at_bounds = np.array([[1.0, -2.0], [-1.0, 2.0]])
    assert policy_actions.action_figures(at_bounds, low, high) == {"mean_abs": 1.0, "at_bound": 1.0}
    # the second dimension's 1.0 is half way to its bound: scaled 0.5
    inside = np.array([[0.0, 1.0], [1.0, 0.0]])
    assert policy_actions.action_figures(inside, low, high) == pytest.approx({"mean_abs": 0.375, "at_bound": 0.25})
    near = np.array([[0.9995, 0.0]])
    assert policy_actions.action_figures(near, low, high)["at_bound"] == 0.5
    assert policy_actions.action_figures(near, low, high, atol=1e-4)["at_bound"] == 0.0
    with pytest.raises(ValueError, match=r"actions of shape \(3,\) do not match bounds of shape \(2,\)"):
        policy_actions.action_figures(np.zeros((1, 3)), low, high)
    with pytest.raises(ValueError, match="the bounds must be finite"):
        policy_actions.action_figures(inside, low, np.array([1.0, np.inf]))
    with pytest.raises(ValueError, match="atol must be >= 0, got -1"):
        policy_actions.action_figures(inside, low, high, atol=-1)


def _saved_run(folder: Path) -> Path:
    # a run as the Zoo leaves it: <run>/<env>_1/<env>.zip, with the settings (a TimeFeatureWrapper) beside it
    log = folder / "runs" / "seed_0" / "tocla" / "Pendulum-v1_1"
    (log / "Pendulum-v1").mkdir(parents=True)
    settings = OrderedDict(env_wrapper=["sb3_contrib.common.wrappers.TimeFeatureWrapper"], policy="MlpPolicy")
    (log / "Pendulum-v1" / "config.yml").write_text(yaml.dump(settings))
    TOCLA("MlpPolicy", TimeFeatureWrapper(gym.make("Pendulum-v1")), seed=0).save(log / "Pendulum-v1.zip")
    (log.parent / "run.json").write_text(json.dumps({"wall_time_s": 1.0}))
    return log / "Pendulum-v1.zip"


def test_a_saved_policy_is_played_in_its_wrappers(tmp_path, monkeypatch):
    model_path = _saved_run(tmp_path)
    figures = policy_actions.play(model_path, "tocla", "Pendulum-v1", episodes=2)
    assert figures["length"] == 200  # the time limit; the time feature makes the observation 4 long
    assert figures["return"] < 0 and 0.0 <= figures["mean_abs"] <= 1.0
    assert policy_actions.play(model_path, "tocla", "Pendulum-v1", episodes=2) == figures  # seeded, deterministic

    # a policy whose every action is the upper bound (Pendulum's 2): all at a bound, the cost 0.001 u^2 in the return
    def at_the_bound(self, observation, state=None, episode_start=None, deterministic=False):
        return np.full((len(observation), 1), 2.0, dtype=np.float32), None

    monkeypatch.setattr(TOCLA, "predict", at_the_bound)
    figures = policy_actions.play(model_path, "tocla", "Pendulum-v1")
    assert (figures["mean_abs"], figures["at_bound"], figures["length"]) == (1.0, 1.0, 200)
    with pytest.raises(ValueError, match="episodes must be >= 1, got 0"):
        policy_actions.play(model_path, "tocla", "Pendulum-v1", episodes=0)


def test_the_script_reads_every_finished_run_with_a_model(tmp_path, capsys, monkeypatch):
    _saved_run(tmp_path / "Pendulum-v1")
    (tmp_path / "Pendulum-v1" / "runs" / "seed_1" / "tocla").mkdir(parents=True)  # cut short: no run.json, no model
    argv = ["x", "--folder", str(tmp_path), "--envs", "Pendulum-v1", "--algos", "tocla", "--output", str(tmp_path / "f.json")]
    monkeypatch.setattr("sys.argv", argv)
    policy_actions.main()
    assert "Pendulum-v1                tocla        seed_0: return" in capsys.readouterr().out
    figures = json.loads((tmp_path / "f.json").read_text())
    assert list(figures["Pendulum-v1"]["tocla"]) == ["seed_0"]


def test_the_script_says_what_it_found_nothing_of(tmp_path, monkeypatch):
    # a folder with a recipe run alone (a run.json, its model left on the machine that trained it)
    run = tmp_path / "Pendulum-v1" / "runs" / "seed_0" / "tocla"
    run.mkdir(parents=True)
    (run / "run.json").write_text(json.dumps({"wall_time_s": 1.0}))
    output = tmp_path / "f.json"

    def refusal(*argv: str) -> str:
        monkeypatch.setattr("sys.argv", ["x", "--output", str(output), *argv])
        with pytest.raises(SystemExit) as exit_info:
            policy_actions.main()
        assert not output.exists()
        return str(exit_info.value)

    typo = tmp_path / "Pendulum"
    assert refusal("--folder", str(typo), "--envs", "Pendulum-v1", "--algos", "tocla") == (
        f"no finished run with its model of tocla on Pendulum-v1 in {typo}: it is not a folder"
    )
    # the default --algos, the paper's four
    assert refusal("--folder", str(tmp_path), "--envs", "Pendulum-v1") == (
        "no finished run with its model of ac_paper, cacla_paper, fac_paper, tocla_paper on Pendulum-v1 in "
        f"{tmp_path}: it holds finished runs of tocla on Pendulum-v1 only (--algos chooses)"
    )
    assert "the finished runs of tocla on Pendulum-v1 have no <env>_1/<env>.zip" in refusal(
        "--folder", str(tmp_path), "--envs", "Pendulum-v1", "--algos", "tocla"
    )
    assert "it holds no finished run of these tasks" in refusal(
        "--folder", str(tmp_path), "--algos", "tocla", "--envs", "Hopper-v5"
    )
