"""``python -m sb3_tocla.tuning``: see :mod:`sb3_tocla.tuning.cli`."""

from sb3_tocla.tuning.cli import main

# guarded: a spawned worker process must not start a study of its own
if __name__ == "__main__":
    raise SystemExit(main())
