"""``python -m sb3_tocla.experiments``: the same as ``sb3-tocla-experiments``."""

from sb3_tocla.experiments.cli import main

# guarded: a spawned worker process must not start an experiment of its own
if __name__ == "__main__":
    raise SystemExit(main())
