"""save/load restores everything learning depends on, and training continues identically."""

import numpy as np
import pytest
import torch as th
from conftest import ALGOS, SMALL_NET, MoveToTarget
from stable_baselines3 import A2C
from stable_baselines3.common.env_util import make_vec_env

from sb3_tocla import AC, CACLA, FAC, TOCLA


def params(model):
    return th.cat([p.detach().flatten() for p in model.policy.parameters()])


def fresh_env(n_envs=1):
    return make_vec_env(MoveToTarget, n_envs=n_envs, env_kwargs=dict(max_steps=7), seed=123)


@pytest.mark.parametrize("algo", ALGOS)
def test_save_load_round_trip(algo, tmp_path):
    kwargs = dict(td_lambda=0.9) if algo.__name__ in ("FAC", "TOCLA") else {}
    model = algo(
        "MlpPolicy", fresh_env(2), critic_learning_rate=1e-2, seed=0, policy_kwargs=SMALL_NET, exploration_decay=0.9, **kwargs
    )
    model.learn(200)  # 100 steps per env: the windows are part-filled
    model.save(tmp_path / "model.zip")
    loaded = algo.load(tmp_path / "model.zip")

    obs = np.random.default_rng(0).uniform(-1, 1, size=(20, 1)).astype(np.float32)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    assert th.equal(params(model), params(loaded))
    for name in ("actor_optimizer", "critic_optimizer"):
        saved = getattr(model.policy, name).state_dict()["state"]
        restored = getattr(loaded.policy, name).state_dict()["state"]
        assert saved.keys() == restored.keys() and len(saved) > 0
        for key in saved:
            assert th.equal(saved[key]["exp_avg"], restored[key]["exp_avg"])
            assert th.equal(saved[key]["exp_avg_sq"], restored[key]["exp_avg_sq"])
    np.testing.assert_array_equal(model.exploration_stds, loaded.exploration_stds)
    assert model.exploration_stds[0] < 1.0
    assert loaded._episode_num == model._episode_num > 0
    assert loaded.num_timesteps == model.num_timesteps
    assert type(loaded) is algo and loaded.policy.actor_optimizer.defaults["eps"] == 0.01
    if kwargs:
        assert loaded.td_lambda == 0.9 and loaded.return_horizon == 40


@pytest.mark.parametrize("algo", ALGOS)
def test_continues_identically(algo, tmp_path):
    """A loaded model trained on from the same env state does what the original does."""
    model = algo("MlpPolicy", fresh_env(), seed=0, policy_kwargs=SMALL_NET)
    model.learn(100)
    model.save(tmp_path / "model.zip")
    loaded = algo.load(tmp_path / "model.zip", env=fresh_env())

    model.set_env(fresh_env())
    model.get_env().seed(model.seed)  # load() seeds the new env with the model's seed; do the same here
    model.learn(150, reset_num_timesteps=False)
    loaded.learn(150, reset_num_timesteps=False)
    assert loaded.num_timesteps == model.num_timesteps == 250
    assert th.equal(params(model), params(loaded))


def test_learn_continues_without_reset():
    model = ALGOS[3]("MlpPolicy", fresh_env(), seed=0, policy_kwargs=SMALL_NET)
    model.learn(10)
    obs = model._last_obs.copy()
    pending = len(model._return_estimators[0])
    model.learn(0, reset_num_timesteps=False)
    np.testing.assert_array_equal(model._last_obs, obs)
    assert len(model._return_estimators[0]) == pending
    model.learn(5, reset_num_timesteps=False)
    assert model.num_timesteps == 15
    model.learn(5)  # reset: a new count and a new episode
    assert model.num_timesteps == 5


def test_set_env_and_load_with_other_n_envs(tmp_path):
    model = ALGOS[0]("MlpPolicy", fresh_env(), seed=0, policy_kwargs=SMALL_NET)
    model.learn(20)
    model.set_env(fresh_env())
    model.learn(20)
    with pytest.raises(AssertionError):
        model.set_env(fresh_env(2))
    model.save(tmp_path / "m.zip")
    loaded = ALGOS[0].load(tmp_path / "m.zip", env=fresh_env(3))
    loaded.learn(30)
    assert loaded.exploration_stds.shape == (3,)


def test_optimizer_kwargs_update_the_defaults():
    model = ALGOS[3]("MlpPolicy", MoveToTarget(), policy_kwargs=dict(optimizer_kwargs=dict(weight_decay=1e-4)))
    defaults = model.policy.critic_optimizer.defaults
    assert defaults["eps"] == 0.01 and defaults["fused"] and defaults["weight_decay"] == 1e-4
    plain = ALGOS[3]("MlpPolicy", MoveToTarget(), policy_kwargs=dict(optimizer_kwargs=dict(eps=1e-8, fused=False)))
    assert plain.policy.actor_optimizer.defaults["eps"] == 1e-8
    sgd = ALGOS[3]("MlpPolicy", MoveToTarget(), policy_kwargs=dict(optimizer_class=th.optim.SGD))
    assert isinstance(sgd.policy.actor_optimizer, th.optim.SGD)


@pytest.mark.parametrize("saver, loader", [(TOCLA, CACLA), (CACLA, TOCLA), (FAC, AC), (AC, FAC), (TOCLA, FAC), (FAC, TOCLA)])
def test_another_algorithms_file_is_refused(saver, loader, tmp_path):
    saver("MlpPolicy", MoveToTarget(), policy_kwargs=SMALL_NET).save(tmp_path / "model.zip")
    with pytest.raises(
        ValueError, match=rf"saved by {saver.__name__}, not by {loader.__name__}: load it with {saver.__name__}.load"
    ):
        loader.load(tmp_path / "model.zip")
    assert type(saver.load(tmp_path / "model")) is saver  # ".zip" may be left out, as in SB3


def test_an_sb3_file_is_refused(tmp_path):
    A2C("MlpPolicy", "Pendulum-v1", n_steps=4).save(tmp_path / "a2c.zip")
    with pytest.raises(ValueError, match=r"saved by an algorithm of another library .*stable_baselines3.* not by TOCLA"):
        TOCLA.load(tmp_path / "a2c.zip")


def test_a_file_without_the_algorithm_name_is_recognised(tmp_path):
    # files saved before the name was stored: the algorithm follows from its parameters
    for algo in ALGOS:
        model = algo("MlpPolicy", MoveToTarget(), policy_kwargs=SMALL_NET)
        del model._algorithm_name
        model.save(tmp_path / f"{algo.__name__}.zip")
        others = [other for other in ALGOS if other is not algo]
        with pytest.raises(ValueError, match=f"saved by {algo.__name__}, not by {others[0].__name__}"):
            others[0].load(tmp_path / f"{algo.__name__}.zip")
        assert type(algo.load(tmp_path / f"{algo.__name__}.zip")) is algo


def test_a_file_object_loads(tmp_path):
    import io

    buffer = io.BytesIO()
    TOCLA("MlpPolicy", MoveToTarget(), policy_kwargs=SMALL_NET).save(buffer)
    buffer.seek(0)
    assert isinstance(TOCLA.load(buffer), TOCLA)
