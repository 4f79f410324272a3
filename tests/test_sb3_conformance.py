"""What SB3's own tests expect of an algorithm, on our five: policies saved on their own, load's
custom_objects, features extractors, action Boxes of any shape, SB3's forms of net_arch, the
optimiser swapped under the recipe, and Dict observations refused with advice that applies."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import SMALL_NET, MoveToTarget
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor

from sb3_tocla import AC, CACLA, FAC, TOCLA, StreamAC
from sb3_tocla.common.obgd import ObGD

FIVE = [AC, CACLA, FAC, TOCLA, StreamAC]
#: each algorithm with the paper's settings and with the recipe (StreamAC has only the recipe)
SETTINGS = [(algo, None) for algo in FIVE[:4]] + [(algo, "streaming") for algo in FIVE[:4]] + [(StreamAC, "streaming")]
SETTING_IDS = [f"{algo.__name__}-{recipe or 'paper'}" for algo, recipe in SETTINGS]


def make(algo, recipe, env, **kwargs):
    """The model of ``algo`` with its recipe (StreamAC's is built in)."""
    if algo is not StreamAC:
        kwargs["recipe"] = recipe
    return algo("MlpPolicy", env, seed=0, **kwargs)


class MatrixAction(gym.Env):
    """A 3-d observation and a (2, 2) action Box: reward -||a - 0.5||^2, truncated after 20 steps."""

    observation_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
    action_space = spaces.Box(-1.0, 1.0, shape=(2, 2), dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self.np_random.uniform(-1, 1, 3).astype(np.float32), {}

    def step(self, action):
        assert action.shape == (2, 2), f"the env was given an action of shape {action.shape}"
        self.t += 1
        reward = -float(np.sum((action - 0.5) ** 2))
        return self.np_random.uniform(-1, 1, 3).astype(np.float32), reward, False, self.t >= 20, {}


class TanhFeatures(BaseFeaturesExtractor):
    """A learned features extractor: one linear layer and tanh."""

    def __init__(self, observation_space: spaces.Box, features_dim: int = 8):
        super().__init__(observation_space, features_dim)
        self.layer = th.nn.Linear(observation_space.shape[0], features_dim)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return th.tanh(self.layer(observations))


# ---- a policy saved on its own (SB3's test_save_load: policy.save / Policy.load) ----------------------


@pytest.mark.parametrize("algo, recipe", SETTINGS, ids=SETTING_IDS)
def test_a_policy_saved_on_its_own_loads_and_acts_the_same(algo, recipe, tmp_path):
    model = make(algo, recipe, MoveToTarget(), policy_kwargs=SMALL_NET)
    model.learn(150)
    model.policy.save(tmp_path / "policy.pkl")
    loaded = type(model.policy).load(tmp_path / "policy.pkl")

    obs = np.random.default_rng(0).uniform(-1, 1, size=(16, 1)).astype(np.float32)
    np.testing.assert_array_equal(model.policy.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    for name in ("actor_optimizer", "critic_optimizer"):
        saved, restored = getattr(model.policy, name), getattr(loaded, name)
        assert type(restored) is type(saved)
        assert restored.param_groups[0]["lr"] == saved.param_groups[0]["lr"] > 0


# ---- load's custom_objects (SB3's test_save_load: custom_objects={"learning_rate": ...}) -------------


@pytest.mark.parametrize("algo", [AC, TOCLA, StreamAC])
def test_learning_rate_in_custom_objects_sets_both_networks_rates(algo, tmp_path):
    model = algo("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=SMALL_NET)
    model.learn(50)
    model.save(tmp_path / "model.zip")

    loaded = algo.load(tmp_path / "model.zip", custom_objects={"learning_rate": 2e-5})
    assert loaded.learning_rate == loaded.actor_learning_rate == loaded.critic_learning_rate == 2e-5
    assert loaded.policy.actor_optimizer.param_groups[0]["lr"] == 2e-5
    assert loaded.policy.critic_optimizer.param_groups[0]["lr"] == 2e-5

    # a rate given by its own name wins over the one rate
    loaded = algo.load(tmp_path / "model.zip", custom_objects={"learning_rate": 2e-5, "critic_learning_rate": 1e-3})
    assert loaded.policy.actor_optimizer.param_groups[0]["lr"] == 2e-5
    assert loaded.policy.critic_optimizer.param_groups[0]["lr"] == 1e-3

    # as a keyword argument of load, and kept through learn()
    loaded = algo.load(tmp_path / "model.zip", env=MoveToTarget(), learning_rate=3e-5)
    loaded.learn(20, reset_num_timesteps=False)
    assert loaded.policy.actor_optimizer.param_groups[0]["lr"] == 3e-5
    assert loaded.policy.critic_optimizer.param_groups[0]["lr"] == 3e-5


def test_a_bad_learning_rate_at_load_is_refused(tmp_path):
    model = TOCLA("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=SMALL_NET)
    model.save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match=r"custom_objects\['learning_rate'\]"):
        TOCLA.load(tmp_path / "model.zip", custom_objects={"learning_rate": -1.0})


# ---- features extractors (SB3's test_custom_policy: policy_kwargs=dict(features_extractor_class=...)) --


@pytest.mark.parametrize("algo, recipe", SETTINGS, ids=SETTING_IDS)
def test_a_features_extractor_feeds_both_networks_and_learns(algo, recipe, tmp_path):
    policy_kwargs = dict(features_extractor_class=TanhFeatures, features_extractor_kwargs=dict(features_dim=6), **SMALL_NET)
    model = make(algo, recipe, MoveToTarget(), policy_kwargs=policy_kwargs)
    actor_features, critic_features = model.policy.actor[0], model.policy.critic[0]
    assert isinstance(actor_features, TanhFeatures) and isinstance(critic_features, TanhFeatures)
    assert actor_features is not critic_features and model.policy.actor[1].in_features == 6
    before = [f.layer.weight.detach().clone() for f in (actor_features, critic_features)]
    model.learn(100)
    # each network's optimiser trains its own extractor
    for features, start in zip((actor_features, critic_features), before, strict=True):
        assert not th.equal(features.layer.weight, start)

    model.save(tmp_path / "model.zip")
    loaded = algo.load(tmp_path / "model.zip")
    obs = np.linspace(-1, 1, 9, dtype=np.float32)[:, None]
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])


def test_the_flatten_extractor_is_the_flat_observation_itself():
    # SB3's default extractor, passed explicitly: the same networks, the same numbers, the compiled path
    default = TOCLA("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=SMALL_NET).learn(100)
    flatten = TOCLA(
        "MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=dict(features_extractor_class=FlattenExtractor, **SMALL_NET)
    ).learn(100)
    assert type(flatten._learner) is type(default._learner)
    for a, b in zip(default.policy.parameters(), flatten.policy.parameters(), strict=True):
        assert th.equal(a, b)


@pytest.mark.parametrize(
    "policy_kwargs, match",
    [
        (dict(features_extractor_class=th.nn.Linear), "features_extractor_class must be SB3's FlattenExtractor"),
        (dict(features_extractor_class="FlattenExtractor"), "features_extractor_class"),
        (dict(features_extractor_class=TanhFeatures, features_extractor_kwargs=[8]), "features_extractor_kwargs"),
    ],
)
def test_a_bad_features_extractor_is_refused(policy_kwargs, match):
    with pytest.raises(ValueError, match=match):
        AC("MlpPolicy", MoveToTarget(), policy_kwargs=policy_kwargs)


# ---- action Boxes of any shape (SB3's test_spaces: SAC and TD3 take a (2, 2) action Box) ---------------


@pytest.mark.parametrize("algo, recipe", SETTINGS, ids=SETTING_IDS)
def test_an_action_box_of_another_shape_is_flattened_for_the_networks(algo, recipe):
    model = make(algo, recipe, MatrixAction(), policy_kwargs=SMALL_NET)
    assert model.policy.actor[-1].out_features == 4
    model.learn(120)  # the env asserts each action it gets has shape (2, 2)
    action, _ = model.predict(np.zeros(3, dtype=np.float32), deterministic=True)
    assert action.shape == (2, 2)
    actions, _ = model.predict(np.zeros((5, 3), dtype=np.float32))
    assert actions.shape == (5, 2, 2) and np.all(np.abs(actions) <= 1.0)


# ---- net_arch in SB3's forms (SB3's test_custom_policy) ----------------------------------------------


def hidden_widths(network):
    return [layer.out_features for layer in network if isinstance(layer, th.nn.Linear)][:-1]


@pytest.mark.parametrize(
    "net_arch, actor, critic",
    [
        ([16, 8], [16, 8], [16, 8]),
        (dict(pi=[16], vf=[8, 8]), [16], [8, 8]),
        (dict(pi=[8]), [8], []),  # SB3: a network the dict leaves out has no hidden layer
        (dict(vf=[8]), [], [8]),
        ([], [], []),
    ],
)
def test_net_arch_in_sb3s_forms(net_arch, actor, critic):
    model = TOCLA("MlpPolicy", MoveToTarget(), policy_kwargs=dict(net_arch=net_arch))
    assert hidden_widths(model.policy.actor) == actor and hidden_widths(model.policy.critic) == critic
    model.learn(30)


def test_the_old_list_of_a_dict_is_read_with_sb3s_warning():
    with pytest.warns(UserWarning, match=r"net_arch=dict\(pi=..., vf=...\) instead of net_arch=\[dict"):
        model = AC("MlpPolicy", MoveToTarget(), policy_kwargs=dict(net_arch=[dict(pi=[16], vf=[8])]))
    assert hidden_widths(model.policy.actor) == [16] and hidden_widths(model.policy.critic) == [8]


@pytest.mark.parametrize(
    "net_arch",
    [[dict(pi=[8]), dict(vf=[8])], [8, dict(pi=[8])], dict(pi=[8], qf=[8]), dict(pi=[0]), "64,64", [dict(pi=[8], vf=[-1])]],
)
def test_other_net_arch_forms_are_refused_naming_what_was_passed(net_arch):
    with pytest.raises(ValueError, match="net_arch") as refused:
        AC("MlpPolicy", MoveToTarget(), policy_kwargs=dict(net_arch=net_arch))
    assert f"got {net_arch!r}" in str(refused.value)


# ---- the recipe with another optimiser -------------------------------------------------------------


@pytest.mark.parametrize("algo", FIVE[:4])
def test_the_recipe_with_another_optimiser_drops_obgds_arguments(algo):
    with pytest.warns(UserWarning, match="ObGD's step sizes"):
        make(algo, "streaming", MoveToTarget(), policy_kwargs=dict(optimizer_class=th.optim.Adam))
    # with its own learning rates: no warning, Adam with its defaults, and it learns
    model = make(
        algo,
        "streaming",
        MoveToTarget(),
        actor_learning_rate=1e-3,
        critic_learning_rate=1e-3,
        policy_kwargs=dict(optimizer_class=th.optim.Adam, **SMALL_NET),
    )
    for optimizer in (model.policy.actor_optimizer, model.policy.critic_optimizer):
        assert type(optimizer) is th.optim.Adam and "kappa" not in optimizer.defaults
    model.learn(50)
    # the recipe's other settings stay
    assert model.policy.layer_norm and model.policy.observation_normalization == "running"


def test_the_recipe_keeps_the_users_own_optimiser_arguments():
    model = TOCLA(
        "MlpPolicy",
        MoveToTarget(),
        recipe="streaming",
        actor_learning_rate=1e-3,
        critic_learning_rate=1e-3,
        policy_kwargs=dict(optimizer_class=th.optim.SGD, optimizer_kwargs=dict(momentum=0.5)),
    )
    assert type(model.policy.actor_optimizer) is th.optim.SGD and model.policy.critic_optimizer.defaults["momentum"] == 0.5


def test_stream_ac_refuses_another_optimiser_saying_it_needs_obgd():
    with pytest.raises(ValueError, match="StreamAC's eligibility traces need the ObGD step"):
        StreamAC("MlpPolicy", MoveToTarget(), policy_kwargs=dict(optimizer_class=th.optim.Adam))
    # an ObGD subclass is ObGD
    model = StreamAC("MlpPolicy", MoveToTarget(), policy_kwargs=dict(optimizer_class=type("MyObGD", (ObGD,), {})))
    assert isinstance(model.policy.actor_optimizer, ObGD)


# ---- Dict observations (SB3's test_spaces / test_dict_env) ---------------------------------------------


def dict_observation_env():
    env = MoveToTarget()
    return gym.wrappers.TransformObservation(env, lambda obs: {"x": obs}, spaces.Dict({"x": env.observation_space}))


@pytest.mark.parametrize("algo", FIVE)
@pytest.mark.parametrize("policy", ["MlpPolicy", "MultiInputPolicy"])
def test_dict_observations_are_refused_with_how_to_flatten_them(algo, policy):
    with pytest.raises(ValueError, match=r"Dict .*observation spaces are not supported") as refused:
        algo(policy, dict_observation_env())
    assert "FlattenObservation" in str(refused.value) and "MultiInputPolicy`" not in str(refused.value)


@pytest.mark.parametrize("algo", FIVE)
def test_a_flattened_dict_observation_learns(algo):
    model = algo("MlpPolicy", gym.wrappers.FlattenObservation(dict_observation_env()), seed=0, policy_kwargs=SMALL_NET)
    model.learn(30)


@pytest.mark.parametrize("algo, recipe", SETTINGS, ids=SETTING_IDS)
def test_a_model_loaded_only_to_act_takes_sb3s_rate_of_zero(algo, recipe, tmp_path):
    # the Zoo's enjoy loads with custom_objects={"learning_rate": 0.0, "lr_schedule": ...}: the model acts, nothing learns
    model = make(algo, recipe, MoveToTarget(), policy_kwargs=SMALL_NET)
    model.learn(50)
    model.save(tmp_path / "model.zip")
    custom_objects = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
    loaded = algo.load(tmp_path / "model.zip", custom_objects=custom_objects)
    obs = np.linspace(-1, 1, 5, dtype=np.float32)[:, None]
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    assert loaded.policy.actor_optimizer.param_groups[0]["lr"] == loaded.policy.critic_optimizer.param_groups[0]["lr"] == 0.0
    # with a rate of 0 a learn() moves no weight
    before = [p.detach().clone() for p in loaded.policy.parameters()]
    loaded.set_env(MoveToTarget())
    loaded.learn(30)
    assert all(th.equal(a, b) for a, b in zip(before, loaded.policy.parameters(), strict=True))
