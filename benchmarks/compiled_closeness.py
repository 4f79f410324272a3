"""How close the compiled updates keep a learning run to the autograd path, and that a seed repeats it.

Each algorithm with ``recipe="streaming"`` (and StreamAC) learns ``--steps`` steps of Pendulum-v1
three times from one seed: compiled, compiled again, and with ``fast_updates=False`` (autograd and
ObGD's Python step). A callback records every step's executed action. Printed: whether the two
compiled runs are identical (bit for bit), the largest action difference between the compiled and
the autograd run over the first 100 steps and over the whole run, and the first step where they
differ by more than 1e-3 (where rounding has grown into another trajectory).

    python benchmarks/compiled_closeness.py --steps 3000 --output benchmarks/results/compiled_closeness.json
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

torch.set_num_threads(1)

from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

from sb3_tocla import AC, CACLA, FAC, TOCLA, StreamAC  # noqa: E402

ENV_ID = "Pendulum-v1"


class Actions(BaseCallback):
    """Keeps the action each step executed."""

    def __init__(self) -> None:
        super().__init__()
        self.actions: list[np.ndarray] = []

    def _on_step(self) -> bool:
        self.actions.append(self.locals["actions"].copy())
        return True


def actions(algo, fast: bool, steps: int, seed: int) -> np.ndarray:
    kwargs = {} if algo is StreamAC else dict(recipe="streaming")
    model = algo("MlpPolicy", ENV_ID, seed=seed, policy_kwargs=dict(fast_updates=fast), **kwargs)
    callback = Actions()
    model.learn(steps, callback=callback)
    return np.concatenate(callback.actions)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", default=None, help="JSON file for the figures")
    args = parser.parse_args()

    rows = []
    print(f"{'algorithm':10s} {'repeats':>8s} {'max |da|, 100 steps':>20s} {'max |da|, all':>14s} {'parts at step':>14s}")
    for algo in (AC, CACLA, FAC, TOCLA, StreamAC):
        compiled = actions(algo, True, args.steps, args.seed)
        again = actions(algo, True, args.steps, args.seed)
        autograd = actions(algo, False, args.steps, args.seed)
        gap = np.abs(compiled - autograd).max(axis=1)
        parted = np.flatnonzero(gap > 1e-3)
        row = dict(
            algorithm=algo.__name__,
            repeats_bit_for_bit=bool(np.array_equal(compiled, again)),
            max_gap_100=float(gap[:100].max()),
            max_gap=float(gap.max()),
            parts_at_step=int(parted[0]) + 1 if parted.size else None,
        )
        rows.append(row)
        parts = "never" if row["parts_at_step"] is None else str(row["parts_at_step"])
        print(
            f"{row['algorithm']:10s} {row['repeats_bit_for_bit']!s:>8s} {row['max_gap_100']:20.2e} "
            f"{row['max_gap']:14.2e} {parts:>14s}"
        )
    if args.output:
        with open(args.output, "w") as f:
            json.dump(dict(env=ENV_ID, steps=args.steps, seed=args.seed, results=rows), f, indent=1)


if __name__ == "__main__":
    main()
