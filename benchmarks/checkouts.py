"""steps_per_second.py on two source trees, side by side: the speed of a change against its baseline.

Each round runs ``benchmarks/steps_per_second.py --rounds 1`` once with the ``--before`` tree first on
``PYTHONPATH`` and once with the ``--after`` tree, alternating which goes first, so that both see the
same machine load. It prints, per model, the median steps/s of each tree and the median of the
per-round ratios after / before. Make the baseline tree with ``git worktree add /tmp/base <commit>``.

    python benchmarks/checkouts.py --before /tmp/base --after . --rounds 7 --steps 3000 --autograd
    python benchmarks/checkouts.py --before /tmp/base --after . --rounds 11 --steps 10000 --recipe --ours-only --n-envs 1 2
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parent / "steps_per_second.py"


def numba_cache(tree: Path) -> str:
    """A numba cache of the tree's own, named after its compiled sources (never stale, never shared)."""
    sources = sorted((tree / "sb3_tocla" / "common").glob("*.py"))
    digest = hashlib.sha256(b"".join(path.read_bytes() for path in sources)).hexdigest()[:12]
    return str(Path(tempfile.gettempdir()) / "sb3-tocla-checkouts" / digest)


def run_once(
    tree: Path, steps: int, autograd: bool, recipe: bool = False, ours_only: bool = False, n_envs: int = 1
) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as folder:
        output = Path(folder) / "rates.json"
        command = [sys.executable, str(SCRIPT), "--steps", str(steps), "--rounds", "1", "--output", str(output)]
        command += ["--n-envs", str(n_envs)] + ["--autograd"] * autograd + ["--recipe"] * recipe
        command += ["--ours-only"] * ours_only
        env = dict(os.environ, PYTHONPATH=str(tree.resolve()), OMP_NUM_THREADS="1", NUMBA_CACHE_DIR=numba_cache(tree))
        # run from the tree, so that its own package is imported and not the installed one
        subprocess.run(command, cwd=tree, env=env, check=True, stdout=subprocess.DEVNULL)
        results = json.loads(output.read_text())["results"]
    return {row["algorithm"]: row["steps_per_second"] for row in results}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", type=Path, required=True, help="the baseline source tree")
    parser.add_argument("--after", type=Path, required=True, help="the changed source tree")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument(
        "--steps", type=int, default=2000, help="steps per timed learn() call (use 10,000: shorter calls are too noisy here)"
    )
    parser.add_argument("--autograd", action="store_true", help="also time fast_updates=False")
    parser.add_argument("--recipe", action="store_true", help="also time the streaming recipe and StreamAC")
    parser.add_argument("--ours-only", action="store_true", help="leave out SB3's A2C and SAC (SAC takes most of a round)")
    parser.add_argument("--n-envs", type=int, nargs="+", default=[1], help="environments per model, each timed apart")
    parser.add_argument("--output", type=Path, default=None, help="JSON file for the figures")
    args = parser.parse_args()

    rates: dict[str, dict[str, list[float]]] = {"before": {}, "after": {}}
    for r in range(args.rounds):
        order = ("before", "after") if r % 2 == 0 else ("after", "before")
        for label in order:
            for n_envs in args.n_envs:
                tree = getattr(args, label)
                found = run_once(tree, args.steps, args.autograd, args.recipe, args.ours_only, n_envs)
                for name, value in found.items():
                    key = name if n_envs == 1 else f"{name}, {n_envs} envs"
                    rates[label].setdefault(key, []).append(value)
        print(f"round {r + 1} of {args.rounds} done", file=sys.stderr)
    rows = []
    print(f"{'model':24s} {'before':>9s} {'after':>9s} {'after/before':>13s}")
    for name, before in rates["before"].items():
        after = rates["after"][name]
        ratio = float(np.median(np.array(after) / np.array(before)))
        rows.append(dict(model=name, before=before, after=after, median_ratio=ratio))
        print(f"{name:24s} {np.median(before):9.0f} {np.median(after):9.0f} {ratio:13.3f}")
    if args.output:
        figures = dict(steps=args.steps, rounds=args.rounds, n_envs=args.n_envs, results=rows)
        args.output.write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
