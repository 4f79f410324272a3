"""Stream AC(lambda)'s terms: the raw time feature, its sparse initialisation's rounding, its metric."""

import math

import numpy as np
import pytest
import torch as th
from run_state import assert_same, state
from sb3_contrib.common.wrappers import TimeFeatureWrapper
from stable_baselines3.common.env_util import make_vec_env

from sb3_tocla import TOCLA, StreamAC
from sb3_tocla.common.policies import sparse_init_
from sb3_tocla.zoo.curves import RunCurve, binned_returns, last_bin_return
from sb3_tocla.zoo.reference_terms import main as reference_terms_main


def timed_pendulum(seed=2):
    return make_vec_env("Pendulum-v1", n_envs=1, seed=seed, wrapper_class=TimeFeatureWrapper)


@pytest.mark.parametrize("fused", [True, False], ids=["compiled step", "python step"])
def test_the_raw_time_feature_stays_out_of_the_running_statistics(fused, tmp_path):
    model = StreamAC("MlpPolicy", timed_pendulum(), seed=2, policy_kwargs=dict(raw_last_dims=1))
    model.use_fused_step = fused
    model.learn(450)
    mean, var = model.policy.obs_mean.numpy(), model.policy.obs_var.numpy()
    assert mean[-1] == 0.0 and var[-1] == 1.0  # the time feature's statistics never moved
    assert np.all(mean[:-1] != 0.0) and np.all(var[:-1] != 1.0)  # the others did
    # the network sees the time feature as it is (divided by sqrt(1 + 1e-8)), the others normalised
    obs = np.array([[0.3, -0.2, 1.5, 0.75]], np.float32)
    scaled = model.policy.scale_observation(th.as_tensor(obs)).numpy()
    assert scaled[0, -1] == pytest.approx(0.75, rel=1e-7)
    np.testing.assert_allclose(scaled[0, :-1], (obs[0, :-1] - mean[:-1]) / np.sqrt(var[:-1] + 1e-8), rtol=1e-6)
    # kept by save/load, and learning goes on the same
    model.save(tmp_path / "m.zip")
    loaded = StreamAC.load(tmp_path / "m.zip", env=timed_pendulum())
    assert loaded.policy.raw_last_dims == 1 and loaded.policy.normalized_dims == 3
    action, _ = loaded.predict(obs[0], deterministic=True)
    np.testing.assert_array_equal(action, model.predict(obs[0], deterministic=True)[0])


def test_the_raw_time_feature_is_the_same_in_both_engines():
    states = []
    for fused in (True, False):
        model = TOCLA("MlpPolicy", timed_pendulum(), seed=2, recipe="streaming", policy_kwargs=dict(raw_last_dims=1))
        model.use_fused_step = fused
        model.learn(450)
        states.append(state(model))
    assert_same(*states)


def test_raw_last_dims_0_is_the_recipe_as_before():
    states = []
    for kwargs in ({}, {"policy_kwargs": dict(raw_last_dims=0, sparse_rounding="down")}):
        model = TOCLA("MlpPolicy", timed_pendulum(), seed=2, recipe="streaming", **kwargs)
        model.learn(250)
        states.append(state(model))
    assert_same(*states)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(raw_last_dims=4), r"raw_last_dims must be an int in \[0, 4\)"),
        (dict(raw_last_dims=-1), "raw_last_dims must be an int"),
        (dict(raw_last_dims=True), "raw_last_dims must be an int"),
        (dict(raw_last_dims=1, normalize_observations="bounds"), "0 unless normalize_observations='running'"),
        (dict(sparse_rounding="nearest"), "sparse_rounding must be 'down' or 'up', got 'nearest'"),
    ],
)
def test_bad_settings_are_refused(kwargs, match):
    normalize = kwargs.pop("normalize_observations", None)
    with pytest.raises(ValueError, match=match):
        TOCLA("MlpPolicy", timed_pendulum(), recipe="streaming", normalize_observations=normalize, policy_kwargs=kwargs)


@pytest.mark.parametrize(("fan_in", "down", "up"), [(12, 10, 11), (18, 16, 17), (128, 115, 116), (10, 9, 9)])
def test_sparse_initialisation_rounds_down_or_up(fan_in, down, up):
    for rounding, zeros in (("down", down), ("up", up)):
        weight = th.empty(64, fan_in)
        sparse_init_(weight, 0.9, rounding)
        assert (weight == 0).sum(dim=1).tolist() == [zeros] * 64
        assert weight.abs().max() <= 1 / math.sqrt(fan_in)


def test_the_policy_rounds_as_told():
    model = StreamAC("MlpPolicy", timed_pendulum(), policy_kwargs=dict(sparse_rounding="up"))
    first = model.policy.actor[0].weight  # 4 inputs: ceil(3.6) = 4 zeros
    assert (first == 0).all()
    hidden = [m for m in model.policy.critic.modules() if isinstance(m, th.nn.Linear)][1]
    assert (hidden.weight == 0).sum(dim=1).tolist() == [116] * hidden.weight.shape[0]


def test_the_reference_metric_bins_the_training_episodes():
    # episodes of 30,000 steps, ending at 30k, 60k, ..., 210k; returns 1..7
    run = RunCurve(returns=[1, 2, 3, 4, 5, 6, 7], lengths=[30_000] * 7)
    ends, means = binned_returns(run)
    np.testing.assert_array_equal(ends, [50_000, 100_000, 150_000, 200_000, 250_000])
    # (0, 50k]: the episode ending at 30k; (50k, 100k]: 60k, 90k; (100k, 150k]: 120k, 150k; ...
    np.testing.assert_array_equal(means, [1.0, 2.5, 4.5, 6.0, 7.0])
    assert last_bin_return(run, 100_000) == 2.5 and last_bin_return(run, 250_000) == 7.0
    sparse = RunCurve(returns=[1.0, 9.0], lengths=[20_000, 100_000])  # nothing ends in (50k, 100k]
    assert math.isnan(binned_returns(sparse)[1][1]) and math.isnan(last_bin_return(sparse, 100_000))
    with pytest.raises(ValueError, match="steps must be a positive multiple of bin_steps"):
        last_bin_return(run, 120_000)
    with pytest.raises(ValueError, match="before the bin ending at 400000"):
        last_bin_return(run, 400_000)


def test_the_reference_terms_command_reads_a_comparison(tmp_path, capsys):
    # a made-up finished run in the comparison layout: a Monitor file and evaluations
    import json

    folder = tmp_path / "Hopper-v4"
    log = folder / "runs" / "seed_0" / "stream_ac" / "Hopper-v4_1"
    log.mkdir(parents=True)
    (folder / "comparison.json").write_text(json.dumps({"env": "Hopper-v4", "steps": 100_000}))
    rows = "".join(f"{r},{25_000},{i}.0\n" for i, r in enumerate([100.0, 200.0, 300.0, 500.0], start=1))
    (log / "0.monitor.csv").write_text('#{"t_start": 0, "env_id": "Hopper-v4"}\nr,l,t\n' + rows)
    np.savez(log / "evaluations.npz", timesteps=np.array([50_000, 100_000]), results=np.array([[10.0] * 3, [800.0] * 3]))
    (log.parent / "run.json").write_text(json.dumps({"wall_time_s": 10.0, "steps": 100_000, "steps_per_s": 1e4}))
    reference_terms_main([str(tmp_path), "--at", "100000"])
    table = (tmp_path / "reference_terms.md").read_text()
    assert "| Hopper-v4 | stream_ac | 100,000 | 400 ± 0 (1) | 800 ± 0 (1) | 0: 400 | 2,173 |" in table
    assert table in capsys.readouterr().out + "\n"
    with pytest.raises(SystemExit, match="no finished run"):
        reference_terms_main([str(tmp_path), "--at", "2000000"])
