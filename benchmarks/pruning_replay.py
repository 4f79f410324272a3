"""Replay an unpruned study's checkpoint: the episodes two pruning bounds would have saved.

For every child of the study (a candidate with a ``stop_at``) it takes the recorded returns of its
runs and finds where each bound first proves the child no better than ``stop_at``:

- per run (what ``gega.run`` does): run i stops after the first k episodes with
  ``sum_{e<=k} (B - R_ie) / n >= stop_at``, on its own;
- shared (not built: it needs the runs of a genome to see each other's sums): all runs stop after
  the first k with ``sum_i sum_{e<=k} (B - R_ie) / n >= stop_at``, the runs moving in step.

Episodes, not steps: the checkpoint keeps each run's returns and total steps, not the length of
each episode.

    python benchmarks/pruning_replay.py /tmp/prune_ck/unpruned.jsonl --best 100
"""

from __future__ import annotations

import argparse

import gega

MARGIN = 1e-9  # as sb3_tocla.tuning.area_lower_bound: a bound must pass stop_at by a relative margin


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoint")
    parser.add_argument("--best", type=float, default=100.0, help="B: an upper bound of every episode's return")
    args = parser.parse_args()
    result = gega.load_result(args.checkpoint)
    total = per_run_saved = shared_saved = per_run_children = shared_children = children = 0
    for evaluation in result.evaluations:
        runs = [r["returns"] for r in evaluation.get("results") or []]
        total += sum(len(r) for r in runs)
        stop_at = evaluation.get("stop_at")
        if stop_at is None or not runs:
            continue
        children += 1
        n, episodes = len(runs), min(len(r) for r in runs)
        threshold = stop_at * (1 + MARGIN)
        saved = 0
        for returns in runs:
            partial = 0.0
            for k, ret in enumerate(returns[:episodes], 1):
                partial += args.best - ret
                if partial / n >= threshold:
                    saved += episodes - k
                    break
        per_run_saved += saved
        per_run_children += saved > 0
        partial = 0.0
        for k in range(1, episodes + 1):
            partial += sum(args.best - returns[k - 1] for returns in runs)
            if partial / n >= threshold:
                shared_saved += n * (episodes - k)
                shared_children += 1
                break
    print(f"{children} children, {total} episodes in the study")
    for name, stopped, saved in (("per-run", per_run_children, per_run_saved), ("shared", shared_children, shared_saved)):
        print(f"{name} bound: {stopped} children stopped early, {saved} episodes saved ({saved / total:.1%})")


if __name__ == "__main__":
    main()
