"""Fixed-seed trajectories of every algorithm configuration, to check that a refactoring changes nothing.

``record DIR`` trains each configuration (algorithm x compute path x 1 or 2 envs x time-limit
setting, plus the replay options; and the streaming recipe, ObGD, of the five on the compiled step,
the compiled ObGD learner and autograd) for ``--steps`` steps on a small task with terminations and
truncations, and writes, per configuration, the networks' parameters (with the running observation
statistics), the optimisers' states (Adam's moments, ObGD's traces), the critic targets the return
estimators handed out, the exploration sigmas and the reward scaler's statistics; plus the history of a short
GEGA study. ``compare A B`` reports, per configuration, whether two recordings are bit-identical,
and the largest difference where they are not.

    python benchmarks/equivalence.py record /tmp/before
    python benchmarks/equivalence.py compare /tmp/before /tmp/after
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env

from sb3_tocla import AC, CACLA, FAC, TOCLA, StreamAC
from sb3_tocla.common import lambda_return

ALGOS = {"AC": AC, "CACLA": CACLA, "FAC": FAC, "TOCLA": TOCLA, "StreamAC": StreamAC}


class ReachZero(gym.Env):
    """x in [-1, 1]^2 moves by 0.2 a; reward -|x|_1; terminated when |x|_1 < 0.1, truncated after 30 steps."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = self.np_random.uniform(-1.0, 1.0, size=2)
        self.t = 0
        return self.x.astype(np.float32), {}

    def step(self, action):
        self.x = np.clip(self.x + 0.2 * np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self.t += 1
        distance = float(np.abs(self.x).sum())
        return self.x.astype(np.float32), -distance, distance < 0.1, self.t >= 30, {}


def configurations() -> dict[str, dict]:
    """Name -> (algorithm, constructor kwargs, n_envs)."""
    cases: dict[str, dict] = {}
    for name in ("AC", "CACLA", "FAC", "TOCLA"):
        for path in ("compiled", "autograd"):
            for n_envs in (1, 2):
                for bootstrap in (False, True):
                    key = f"{name}-{path}-{n_envs}env-{'bootstrap' if bootstrap else 'terminal'}"
                    kwargs = dict(bootstrap_time_limits=bootstrap, policy_kwargs=dict(fast_updates=path == "compiled"))
                    cases[key] = dict(algo=name, kwargs=kwargs, n_envs=n_envs)
    replays = {
        "CACLA-actor_replay": ("CACLA", dict(actor_update="episode_replay")),
        "CACLA-critic_replay": ("CACLA", dict(critic_update="episode_replay")),
        "CACLA-both_replay": ("CACLA", dict(actor_update="episode_replay", critic_update="episode_replay")),
        "TOCLA-actor_replay": ("TOCLA", dict(actor_update="episode_replay")),
        "CACLA-variance_scaled": ("CACLA", dict(variance_scaled=True)),
    }
    for key, (name, extra) in replays.items():
        for path in ("compiled", "autograd"):
            kwargs = dict(extra, policy_kwargs=dict(fast_updates=path == "compiled"))
            cases[f"{key}-{path}"] = dict(algo=name, kwargs=kwargs, n_envs=1)
    cases["TOCLA-compiled-tanh-K20"] = dict(
        algo="TOCLA", kwargs=dict(return_horizon=20, policy_kwargs=dict(activation_fn=th.nn.Tanh)), n_envs=2
    )
    # the streaming recipe (ObGD): the compiled step ("fused"), the compiled ObGD learner under the
    # Python loop, and autograd; StreamAC's traces take one env
    for name in ALGOS:
        for path in ("fused", "compiled", "autograd"):
            for n_envs in (1,) if name == "StreamAC" else (1, 2):
                kwargs = dict(policy_kwargs=dict(fast_updates=path != "autograd"))
                if name != "StreamAC":
                    kwargs["recipe"] = "streaming"
                cases[f"{name}-recipe-{path}-{n_envs}env"] = dict(
                    algo=name, kwargs=kwargs, n_envs=n_envs, use_fused_step=path == "fused"
                )
    cases["CACLA-recipe-variance_scaled-fused"] = dict(
        algo="CACLA", kwargs=dict(recipe="streaming", variance_scaled=True), n_envs=1, use_fused_step=True
    )
    return cases


_TARGETS: list[float] = []


def _record_targets() -> None:
    """Wrap the estimators' step (once) so that every target they hand out is appended to ``_TARGETS``."""
    for cls in (lambda_return.OneStepReturn, lambda_return.KBoundedLambdaReturn):
        original = cls.__dict__["step"]

        def step(self, *args, _original=original, **kwargs):
            ready = _original(self, *args, **kwargs)
            _TARGETS.extend(target for _, target in ready)
            return ready

        cls.step = step


def record_case(case: dict, steps: int) -> dict[str, np.ndarray]:
    th.manual_seed(0)
    env = make_vec_env(ReachZero, n_envs=case["n_envs"], seed=3)
    kwargs = dict(case["kwargs"])
    policy_kwargs = dict(net_arch=[64, 64], **kwargs.pop("policy_kwargs", {}))
    model = ALGOS[case["algo"]]("MlpPolicy", env, seed=7, policy_kwargs=policy_kwargs, **kwargs)
    model.use_fused_step = case.get("use_fused_step", True)
    _TARGETS.clear()
    model.learn(steps)
    arrays = {f"param/{k}": v.detach().cpu().numpy().copy() for k, v in model.policy.state_dict().items()}
    for net in ("actor", "critic"):
        optimizer = getattr(model.policy, f"{net}_optimizer")
        for i, state in enumerate(optimizer.state.values()):
            for k, v in state.items():
                arrays[f"{net}_optim/{i}/{k}"] = np.asarray(v.detach().cpu().numpy() if isinstance(v, th.Tensor) else v)
    arrays["targets"] = np.asarray(_TARGETS, dtype=np.float64)
    arrays["exploration_stds"] = np.asarray(model.exploration_stds)
    arrays["counters"] = np.asarray([model._n_updates, model.num_timesteps, model._episode_num])
    if model._reward_scaler is not None:  # scale_rewards: the running statistics of the return
        moments = model._reward_scaler.moments
        arrays["reward_scaler"] = np.concatenate(
            [np.ravel(moments.mean), np.ravel(moments.var), np.ravel(moments.count), model._reward_scaler.returns]
        )
    return arrays


def record_gega() -> list:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from gega_problems import study

    result = study(generations=20)
    return [[e["index"], e["genome"], e["fitness"], e["seeds"], e["reused_from"]] for e in result.evaluations]


def record(directory: Path, steps: int, only: str | None) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    for key, case in configurations().items():
        if only and only not in key:
            continue
        np.savez(directory / f"{key}.npz", **record_case(case, steps))
        print("recorded", key, flush=True)
    (directory / "gega.json").write_text(json.dumps(record_gega()))


def compare(a: Path, b: Path) -> int:
    different = 0
    for path in sorted(a.glob("*.npz")):
        other = b / path.name
        if not other.exists():
            print(f"{path.stem}: missing in {b}")
            different += 1
            continue
        x, y = np.load(path), np.load(other)
        worst = ""
        same = set(x.files) == set(y.files)
        for k in x.files:
            if k not in y.files:
                continue
            if x[k].shape != y[k].shape:
                same, worst = False, f"{k}: shape {x[k].shape} vs {y[k].shape}"
                break
            if not np.array_equal(x[k], y[k]):
                same = False
                diff = float(np.max(np.abs(x[k].astype(np.float64) - y[k].astype(np.float64))))
                worst = f"{worst} {k}: {diff:.3g}" if len(worst) < 200 else worst
        different += not same
        print(f"{path.stem}: {'identical' if same else 'DIFFERENT' + worst}")
    gega_same = (a / "gega.json").read_text() == (b / "gega.json").read_text()
    print(f"gega: {'identical' if gega_same else 'DIFFERENT'}")
    return different + (not gega_same)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("directory", type=Path)
    rec.add_argument("--steps", type=int, default=3000)
    rec.add_argument("--only", help="record only the configurations whose name contains this")
    cmp = sub.add_parser("compare")
    cmp.add_argument("a", type=Path)
    cmp.add_argument("b", type=Path)
    args = parser.parse_args()
    th.set_num_threads(1)
    if args.command == "record":
        _record_targets()
        record(args.directory, args.steps, args.only)
    else:
        sys.exit(1 if compare(args.a, args.b) else 0)


if __name__ == "__main__":
    main()
