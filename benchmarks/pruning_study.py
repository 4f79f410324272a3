"""The learning steps that exact pruning saves on a real GEGA study, and a check that it changes nothing else.

The same study (by default TOCLA on MountainCarContinuous-v0, the paper's search space, every genome
scored by Equ. 16 through ``SB3Fitness``) runs three times from the same seed: without pruning
("unpruned"), with each run bounding the fitness on its own ("per-run", ``share_bounds=False``),
and with the runs of a genome bounding it together ("shared", the default). The script checks that
all have the same trajectory (every candidate's genome, parents, memory reuse, stop_at and
accept/reject decision; the per-generation best, mean and std; the final population; the best) and
counts, from each study's checkpoint, the environment steps and episodes that its learning runs went
through (all of them: a pruned genome run again in full counts twice). It prints the savings and
writes the figures as JSON.

    python benchmarks/pruning_study.py --generations 20 --episodes 150 --workers 2 --checkpoints runs/pruning
    python benchmarks/pruning_study.py --generations 2 --episodes 3 --population 4 --output /tmp/tiny.json

With ``--checkpoints DIR`` the checkpoints (and each finished study's figures) are kept there and a
stopped benchmark resumes; ``--arms`` runs some of the three (unpruned first: the others are
compared with it).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import gega
from sb3_tocla.tuning import SB3Fitness, paper_genes

RESULTS = Path(__file__).parent / "results" / "pruning_study.json"


def trajectory(result: gega.Result) -> dict[str, Any]:
    """What pruning must leave as it is: every decision of the GA and its statistics."""
    keys = ("index", "generation", "genome", "parents", "reused_from", "stop_at", "accepted", "seeds")
    return dict(
        candidates=[{k: e[k] for k in keys} for e in result.evaluations],
        generations=result.generations,
        population=result.population,
        best=[result.best_genome, result.best_fitness],
        stop_reason=result.stop_reason,
    )


def work(checkpoint: Path) -> dict[str, int]:
    """The environment steps and episodes of every learning run the checkpoint records."""
    runs = [json.loads(line) for line in checkpoint.read_text().splitlines()[1:]]
    results = [r["result"] for r in runs if r["type"] == "run" and r["result"] is not None]
    return dict(steps=sum(r["steps"] for r in results), episodes=sum(len(r["returns"]) for r in results), runs=len(results))


ARMS = {"unpruned": dict(prune=False), "per-run": dict(prune=True, share_bounds=False), "shared": dict(prune=True)}


def study(args: argparse.Namespace, options: dict[str, bool], checkpoint: Path) -> tuple[gega.Result, float]:
    fitness = SB3Fitness(args.algo, args.env, args.fixed_kwargs, episodes=args.episodes, repeats=args.repeats, best=args.best)
    ga = gega.GEGA(
        paper_genes(args.algo), population_size=args.population, generations=args.generations, batch=args.batch, seed=args.seed
    )
    metadata = dict(algo=args.algo, env=args.env, fixed_kwargs=args.fixed_kwargs, episodes=args.episodes, best=args.best)
    start = time.perf_counter()
    result = gega.run(
        ga,
        fitness.as_fitness(),
        workers=args.workers,
        checkpoint=checkpoint,
        resume=checkpoint.exists(),
        **options,
        verbose=args.verbose,
        metadata=metadata,
    )
    return result, time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="TOCLA", type=str.upper)
    parser.add_argument("--env", default="MountainCarContinuous-v0")
    parser.add_argument("--population", type=int, default=8)
    parser.add_argument("--generations", type=int, default=50)
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--best", type=float, default=100.0, help="B: an upper bound of every episode's return")
    parser.add_argument("--batch", type=int, default=1)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fixed-kwargs", type=json.loads, default={}, help="constructor arguments of every model, as JSON")
    parser.add_argument("--checkpoints", type=Path, default=None, help="keep the checkpoints here (and resume from them)")
    parser.add_argument("--output", type=Path, default=RESULTS)
    parser.add_argument("--arms", nargs="+", choices=list(ARMS), default=list(ARMS))
    parser.add_argument("--verbose", type=int, default=1)
    args = parser.parse_args()

    if "unpruned" not in args.arms:
        parser.error("--arms must include unpruned: the others are compared with it")
    with tempfile.TemporaryDirectory() as scratch:
        folder = args.checkpoints or Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        rows = {}
        results = {}
        for name in [a for a in ARMS if a in args.arms]:
            checkpoint, finished = folder / f"{name}.jsonl", folder / f"{name}.json"
            if finished.exists():  # a study finished by an earlier start of the benchmark
                rows[name], results[name] = json.loads(finished.read_text()), gega.load_result(checkpoint)
            else:
                result, seconds = study(args, ARMS[name], checkpoint)
                results[name] = result
                rows[name] = dict(
                    wall_time_s=seconds,
                    evaluated=result.n_evaluated,
                    pruned=result.n_pruned,
                    best_fitness=result.best_fitness,
                    **work(checkpoint),
                )
                finished.write_text(json.dumps(rows[name]) + "\n")
            print(
                f"{name:>8}: {rows[name]['steps']:>10} steps, {rows[name]['episodes']:>6} episodes, "
                f"{rows[name]['pruned']:>3} pruned, {rows[name]['wall_time_s']:8.1f} s",
                flush=True,
            )

    unpruned = rows["unpruned"]
    figures: dict[str, Any] = dict(
        study={k: v for k, v in vars(args).items() if k not in ("checkpoints", "output", "verbose", "arms")},
        machine=dict(
            platform=platform.platform(), processor=platform.processor(), cpus=os.cpu_count(), python=sys.version.split()[0]
        ),
        unpruned=unpruned,
    )
    identical = True
    for name in rows:
        if name == "unpruned":
            continue
        same = trajectory(results[name]) == trajectory(results["unpruned"])
        identical &= same
        saving = dict(
            steps=1.0 - rows[name]["steps"] / unpruned["steps"],
            episodes=1.0 - rows[name]["episodes"] / unpruned["episodes"],
            wall_time=1.0 - rows[name]["wall_time_s"] / unpruned["wall_time_s"],
        )
        print(
            f"{name}: trajectory identical to the unpruned study's: {same}; saved {saving['steps']:.1%} of the steps, "
            f"{saving['episodes']:.1%} of the episodes, {saving['wall_time']:.1%} of the wall time"
        )
        figures[name] = dict(rows[name], identical=same, saving=saving)
    figures["identical"] = identical
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(figures, indent=1) + "\n")
    print(f"written: {args.output}")
    return 0 if identical else 1


if __name__ == "__main__":
    raise SystemExit(main())
