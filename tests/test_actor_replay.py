"""The episode-end replay actor of CACLA and TOCLA, and CACLA's replay critic (the variant of the paper's authors' code)."""

import numpy as np
import pytest
import torch as th
from conftest import SMALL_NET, MoveToTarget
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_tocla import CACLA, TOCLA
from sb3_tocla.common.replay import ReplayBuffer

REPLAY = dict(actor_update="episode_replay")


def actor_params(model) -> th.Tensor:
    return th.cat([p.detach().flatten() for p in model.policy.actor.parameters()]).clone()


def critic_params(model) -> th.Tensor:
    return th.cat([p.detach().flatten() for p in model.policy.critic.parameters()]).clone()


def steps_where_changed(model, params, steps: int) -> list[int]:
    """Learn for ``steps`` steps and return the steps after which ``params(model)`` had changed."""
    changed_at: list[int] = []

    class Watch(BaseCallback):
        def _on_training_start(self) -> None:
            self.last = params(self.model)

        def _on_step(self) -> bool:
            now = params(self.model)
            if not th.equal(now, self.last):
                changed_at.append(self.model.num_timesteps)
            self.last = now
            return True

    model.learn(steps, callback=Watch())
    return changed_at


ACTOR_FIELDS = {"obs": ((1,), np.float32), "actions": ((1,), np.float32), "advantages": ((), np.float64)}


def test_buffer_keeps_the_latest_samples():
    buffer = ReplayBuffer(3, ACTOR_FIELDS)
    assert buffer.sample(np.random.default_rng(0), 8) is None
    for k in range(5):
        buffer.add(obs=np.array([[k]]), actions=np.array([[10 * k]]), advantages=np.array([k - 2.5]))
    assert len(buffer) == 3 and sorted(buffer.fields["obs"].ravel().tolist()) == [2.0, 3.0, 4.0]
    batch = buffer.sample(np.random.default_rng(0), 64)
    assert set(batch["obs"].ravel().tolist()) == {2.0, 3.0, 4.0}
    # every field of a sample came with it
    np.testing.assert_array_equal(batch["actions"].ravel(), 10 * batch["obs"].ravel())
    np.testing.assert_array_equal(batch["advantages"], batch["obs"].ravel() - 2.5)


@pytest.mark.parametrize("algo", [CACLA, TOCLA])
def test_actor_learns_only_at_episode_ends(algo):
    model = algo("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=SMALL_NET, **REPLAY)
    changed_at = steps_where_changed(model, actor_params, 300)
    # MoveToTarget's episodes last 10 steps: the actor moves at their ends, and only there
    assert changed_at and all(t % 10 == 0 for t in changed_at)
    assert model._n_actor_updates > 0 and len(model._actor_replay) >= 290


def replay_return_on_move_to_target(algo, steps=3000, gradient_steps=20, **replay) -> float:
    # the mean return of 50 deterministic episodes after `steps` of learning with replay (untrained:
    # -4 to -6). Episodes of 10 steps: `gradient_steps` replay steps of 32 samples per episode.
    # MoveToTarget's time limit only cuts an endless task short: bootstrapping is the right treatment
    model = algo(
        "MlpPolicy",
        MoveToTarget(),
        seed=0,
        exploration_std=0.5,
        policy_kwargs=SMALL_NET,
        replay_gradient_steps=gradient_steps,
        bootstrap_time_limits=True,
        **replay,
    )
    model.learn(steps)
    after, _ = evaluate_policy(model, Monitor(MoveToTarget()), n_eval_episodes=50, deterministic=True)
    return after


@pytest.mark.parametrize("algo", [CACLA, TOCLA])
def test_replay_actor_learns_move_to_target(algo):
    # 2,000 steps and 10 replay steps an episode: -0.50 to -0.54 at seeds 0-2 for both (3,000 and 20: -0.50 to -0.82)
    after = replay_return_on_move_to_target(algo, steps=2000, gradient_steps=10, **REPLAY)
    assert after > -1.2, f"{algo.__name__} return {after:.2f}"


def test_replay_state_is_saved_and_the_run_continues_identically(tmp_path):
    model = TOCLA("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=SMALL_NET, **REPLAY)
    model.learn(55)
    model.save(tmp_path / "model.zip")
    loaded = TOCLA.load(tmp_path / "model.zip", env=MoveToTarget())
    assert loaded.actor_update == "episode_replay" and len(loaded._actor_replay) == len(model._actor_replay) >= 50
    np.testing.assert_array_equal(loaded._actor_replay.fields["obs"], model._actor_replay.fields["obs"])
    # the same draws from here on: the replay generator's state came with the model
    assert loaded._replay_rng.integers(0, 1 << 30) == model._replay_rng.integers(0, 1 << 30)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(actor_update="replay"), "actor_update"),
        (dict(actor_update="episode_replay", variance_scaled=True), "variance_scaled"),
        (dict(replay_batch_size=0), "replay_batch_size"),
        (dict(replay_buffer_size=2.5), "replay_buffer_size"),
        (dict(replay_max_grad_norm=0.0), "replay_max_grad_norm"),
        (dict(critic_update="offline"), "critic_update"),
    ],
)
def test_bad_replay_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        CACLA("MlpPolicy", MoveToTarget(), **kwargs)


# ---- CACLA's replay critic --------------------------------------------------------------------------

BOTH_REPLAYS = dict(actor_update="episode_replay", critic_update="episode_replay")


def test_transition_buffer_keeps_the_latest_transitions():
    fields = {"obs": ((1,), np.float32), "rewards": ((), np.float64), "next_obs": ((1,), np.float32), "terminals": ((), bool)}
    buffer = ReplayBuffer(3, fields)
    assert buffer.sample(np.random.default_rng(0), 4) is None
    for k in range(5):
        buffer.add(obs=np.array([[k]]), rewards=[float(k)], next_obs=np.array([[k + 1]]), terminals=[k == 4])
    assert len(buffer) == 3
    batch = buffer.sample(np.random.default_rng(0), 64)
    obs, rewards, next_obs, terminals = (batch[name] for name in fields)
    assert set(obs.ravel().tolist()) == {2.0, 3.0, 4.0}
    # every field of a transition came with it
    np.testing.assert_array_equal(rewards, obs.ravel())
    np.testing.assert_array_equal(next_obs.ravel(), obs.ravel() + 1)
    np.testing.assert_array_equal(terminals, obs.ravel() == 4)


def test_replay_critic_learns_only_at_episode_ends():
    model = CACLA("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=SMALL_NET, critic_update="episode_replay")
    changed_at = steps_where_changed(model, critic_params, 300)
    assert len(changed_at) == 30 and all(t % 10 == 0 for t in changed_at)
    # the actor, online here, still steps within episodes
    assert model._n_actor_updates > 30 and len(model._critic_replay) == 300


def test_replay_critic_fits_the_one_step_target():
    # gamma = 0, so the target is the reward: the replay steps fit V(S) to the buffer's rewards
    model = CACLA("MlpPolicy", MoveToTarget(), seed=0, gamma=0.0, policy_kwargs=SMALL_NET, **BOTH_REPLAYS)
    model.learn(9)  # no episode has ended: the critic has not stepped
    buffer = model._critic_replay
    fields = buffer.fields

    def td_error() -> float:
        policy = model.policy
        with th.no_grad():
            v = policy.value(policy.scale_observation(th.as_tensor(fields["obs"][: len(buffer)])))
            v_next = policy.value(policy.scale_observation(th.as_tensor(fields["next_obs"][: len(buffer)])))
        not_terminal = th.as_tensor(~fields["terminals"][: len(buffer)], dtype=th.float32)
        target = th.as_tensor(fields["rewards"][: len(buffer)], dtype=th.float32) + model.gamma * not_terminal * v_next
        return float((target - v).square().mean())

    before = td_error()
    for _ in range(3):
        model._on_episode_end(0)
    assert td_error() < 0.5 * before


def test_replay_critic_state_is_saved():
    model = CACLA("MlpPolicy", MoveToTarget(), seed=0, policy_kwargs=SMALL_NET, **BOTH_REPLAYS)
    model.learn(55)
    import io

    buffer = io.BytesIO()
    model.save(buffer)
    buffer.seek(0)
    loaded = CACLA.load(buffer, env=MoveToTarget())
    assert loaded.critic_update == "episode_replay" and len(loaded._critic_replay) == len(model._critic_replay) == 55
    np.testing.assert_array_equal(loaded._critic_replay.fields["next_obs"], model._critic_replay.fields["next_obs"])


def test_cacla_with_both_replays_learns_move_to_target():
    after = replay_return_on_move_to_target(CACLA, **BOTH_REPLAYS)
    assert after > -1.2, f"CACLA return {after:.2f}"
