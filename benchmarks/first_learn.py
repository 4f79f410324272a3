"""How long a new user's first ``learn(1000)`` takes: cold (an empty numba cache) and warm.

Each measurement is a fresh Python process with ``NUMBA_CACHE_DIR`` set to a folder of its own,
empty for the cold run; the warm run is a second process on the folder the cold one filled. The
figure is the call a user makes, ``Algo("MlpPolicy", env).learn(1000)``, with the import of the
package (``import sb3_tocla``); the import of torch, SB3 and gymnasium before it, which no change of
ours shortens, is printed apart, and the JSON has every part.

    python benchmarks/first_learn.py                      # the five, paper settings and recipe
    python benchmarks/first_learn.py --only TOCLA --rounds 3
    python benchmarks/first_learn.py --json results.json
    python benchmarks/first_learn.py --code /tmp/before --code .   # two checkouts, case by case in turn

The paper settings learn on MountainCarContinuous-v0, the recipe on Pendulum-v1 (StreamAC has the
recipe only). The machine should be otherwise idle: compilation is CPU-bound.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

# (algorithm, recipe, env)
CASES = [
    *((name, None, "MountainCarContinuous-v0") for name in ("AC", "CACLA", "FAC", "TOCLA")),
    *((name, "streaming", "Pendulum-v1") for name in ("AC", "CACLA", "FAC", "TOCLA")),
    ("StreamAC", "streaming", "Pendulum-v1"),
]

# run in the child: the times of the imports, the constructor and learn(), as JSON on the last line
CHILD = """
import json, sys, time
start = time.perf_counter()
import torch
torch.set_num_threads(1)
import stable_baselines3, gymnasium
imported = time.perf_counter()
import sb3_tocla
name, recipe, env, steps = sys.argv[1], sys.argv[2] or None, sys.argv[3], int(sys.argv[4])
algo = getattr(sb3_tocla, name)
kwargs = {} if name == "StreamAC" else dict(recipe=recipe)
model = algo("MlpPolicy", env, seed=0, **kwargs)
built = time.perf_counter()
model.learn(steps)
learned = time.perf_counter()
print(json.dumps(dict(imports=imported - start, package_and_model=built - imported, learn=learned - built,
                      total=learned - start)))
"""


def measure(name: str, recipe: str | None, env: str, steps: int, cache: Path, code: Path | None = None) -> dict[str, float]:
    """
    One fresh process's first ``learn(steps)``.

    :param name: the algorithm's class name
    :param recipe: None or ``"streaming"``
    :param env: the gymnasium id
    :param steps: the steps of ``learn()``
    :param cache: numba's cache folder for this process
    :param code: a checkout whose package to import (first on ``PYTHONPATH``), or None for the installed one
    :return: the seconds of the imports, the package import and the constructor, ``learn()``, and all
    """
    environment = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "OMP_NUM_THREADS": "1"}
    if code is not None:
        environment["PYTHONPATH"] = os.pathsep.join([str(code), *filter(None, [os.environ.get("PYTHONPATH")])])
    done = subprocess.run(
        [sys.executable, "-c", CHILD, name, recipe or "", env, str(steps)],
        env=environment,
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"{name} ({recipe}) failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=1, help="cold and warm measurements per case (the median is shown)")
    parser.add_argument("--only", help="only the cases whose algorithm name is this")
    parser.add_argument("--json", type=Path, help="write every measurement here")
    parser.add_argument(
        "--code",
        type=Path,
        action="append",
        help="a checkout to measure (repeat it: each case is measured on each, in turn, under the same load); "
        "default: the installed package",
    )
    args = parser.parse_args()
    results = []
    codes = args.code or [None]
    print(
        f"{'code':<14} {'algorithm':<10} {'recipe':<10} {'env':<26} {'cold s':>8} {'warm s':>8} {'(torch, SB3 s)':>15}",
        flush=True,
    )
    for name, recipe, env in CASES:
        if args.only and name != args.only:
            continue
        runs: dict[Path | None, tuple[list, list]] = {code: ([], []) for code in codes}
        for _ in range(args.rounds):
            for code in codes:  # in turn, so that a change of load falls on each alike
                with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
                    runs[code][0].append(measure(name, recipe, env, args.steps, Path(cache), code))
                    runs[code][1].append(measure(name, recipe, env, args.steps, Path(cache), code))
        for code, (cold, warm) in runs.items():
            row = dict(
                code=None if code is None else str(code),
                algorithm=name,
                recipe=recipe,
                env=env,
                cold_s=statistics.median(m["package_and_model"] + m["learn"] for m in cold),
                warm_s=statistics.median(m["package_and_model"] + m["learn"] for m in warm),
                imports_s=statistics.median(m["imports"] for m in cold + warm),
                cold=cold,
                warm=warm,
            )
            results.append(row)
            times = f"{row['cold_s']:>8.1f} {row['warm_s']:>8.1f} {row['imports_s']:>15.1f}"
            label = "installed" if code is None else code.name
            print(f"{label:<14} {name:<10} {recipe or 'paper':<10} {env:<26} {times}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
