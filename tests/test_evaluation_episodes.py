"""The evaluation-episodes script: how a run's evaluations at the budget ended."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from test_suite_report import _fake_run

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "evaluation_episodes.py"
_SPEC = importlib.util.spec_from_file_location("evaluation_episodes", _PATH)
episodes = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(episodes)


def _evaluations() -> dict[str, np.ndarray]:
    # four evaluations of two episodes, every 250 steps; the third is the best, the last stands still
    return {
        "timesteps": np.array([250, 500, 750, 1000]),
        "results": np.array([[-100.0, -110.0], [50.0, 70.0], [300.0, 280.0], [2.0, -2.0]]),
        "ep_lengths": np.array([[60, 80], [900, 1600], [1000, 1200], [1600, 1600]]),
    }


def test_the_figures_at_the_budget_tell_standing_still_from_falling():
    at_end = episodes.run_figures(_evaluations(), 1000, 1600)
    assert at_end == {
        "steps": 1000,
        "return": 0.0,
        "length": 1600.0,
        "to_the_limit": 2,
        "episodes": 2,
        "best": 290.0,
        "best_at": 750,
        "last_quarter_mean": 0.0,  # the evaluations past 750 steps: the last one
    }
    # read at 600 steps: the evaluation at 500, the best so far; the last quarter is past 450 steps
    early = episodes.run_figures(_evaluations(), 600, 1600)
    assert (early["steps"], early["return"], early["length"], early["to_the_limit"]) == (500, 60.0, 1250.0, 1)
    assert (early["best"], early["best_at"], early["last_quarter_mean"]) == (60.0, 500, 60.0)
    with pytest.raises(ValueError, match="no evaluation within the budget of 100 steps"):
        episodes.run_figures(_evaluations(), 100, 1600)


def test_the_suite_figures_read_every_finished_run(tmp_path, capsys, monkeypatch):
    _fake_run(tmp_path / "Pendulum-v1", "Pendulum-v1", "tocla", 0, -300.0)
    _fake_run(tmp_path / "Pendulum-v1", "Pendulum-v1", "tocla", 2, -500.0)
    (tmp_path / "Pendulum-v1" / "runs" / "seed_1" / "tocla").mkdir(parents=True)  # a run cut short: no run.json
    figures = episodes.suite_figures(tmp_path, ["tocla", "stream_ac"])
    assert list(figures) == ["Pendulum-v1"] and list(figures["Pendulum-v1"]) == ["tocla"]
    by_seed = figures["Pendulum-v1"]["tocla"]
    assert list(by_seed) == ["seed_0", "seed_2"] and list(by_seed["seed_0"]) == ["100000"]
    assert by_seed["seed_2"]["100000"]["return"] == pytest.approx(-500.0)
    assert by_seed["seed_0"]["100000"]["best"] == pytest.approx(-150.0)  # a fake curve from -150 down to -300
    monkeypatch.setattr("sys.argv", ["x", "--folder", str(tmp_path), "--output", str(tmp_path / "f.json")])
    episodes.main()
    assert "tocla      seed_2 at   100,000: return      -500" in capsys.readouterr().out
    assert (tmp_path / "f.json").exists()
