"""
Ctrl-C on the real commands, each run as a subprocess: one SIGINT stops everything within seconds
with exit status 130 and a one-line message, leaves no process behind, records nothing cut short
and starts nothing new, and the same command run again resumes and finishes.

The envs' steps are slowed down (a ``sitecustomize`` on the commands' PYTHONPATH, read by every
process they start) so that the interrupt comes in the middle of the work; the reruns are not slowed.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from conftest import sigint_by_default

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the process table from /proc"),
]

#: the seconds a command may take to stop after the SIGINT
STOP_WITHIN = 10.0

_SLOW_STEPS = """
import os

if os.environ.get("SLOW_STEP"):
    import time

    from gymnasium.envs.classic_control import continuous_mountain_car, pendulum

    def _slowed(step):
        def slow_step(self, action):
            time.sleep(float(os.environ["SLOW_STEP"]))
            return step(self, action)

        return slow_step

    for env_class in (continuous_mountain_car.Continuous_MountainCarEnv, pendulum.PendulumEnv):
        env_class.step = _slowed(env_class.step)
"""

TINY = json.dumps({"policy_kwargs": {"net_arch": [8, 8]}})
# the smoke preset's models with the same small networks (the paper's 400-300 ones cost time and test nothing more here)
TINY_MODELS = ["--kwargs", TINY]


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("site")
    (folder / "sitecustomize.py").write_text(_SLOW_STEPS)
    return folder


def _env(site: Path, slow_step: float | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "SLOW_STEP"}
    env["PYTHONPATH"] = os.pathsep.join([str(site), *filter(None, [os.environ.get("PYTHONPATH")])])
    if slow_step is not None:
        env["SLOW_STEP"] = str(slow_step)
    return env


def _processes() -> dict[int, tuple[int, int, str, int]]:
    # pid -> (parent, session, state, start time) of every process, from /proc/<pid>/stat
    table = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()  # after "pid (name) "
        table[int(entry.name)] = (int(fields[1]), int(fields[3]), fields[0], int(fields[19]))
    return table


def _descendants(pid: int) -> set[tuple[int, int]]:
    # (pid, start time) of every live process below pid
    table = _processes()
    found, frontier = set(), [pid]
    while frontier:
        parent = frontier.pop()
        for child, (ppid, _, state, start) in table.items():
            if ppid == parent and state != "Z":
                found.add((child, start))
                frontier.append(child)
    return found


def _still_alive(snapshot: set[tuple[int, int]], session: int) -> list[int]:
    # the processes of the snapshot that still run, and any other process left in the command's session
    table = _processes()
    alive = {pid for pid, start in snapshot if pid in table and table[pid][3] == start and table[pid][2] != "Z"}
    alive |= {pid for pid, (_, sid, state, _) in table.items() if sid == session and state != "Z"}
    return sorted(alive)


class Command:
    """A command run in a session of its own (so that a SIGINT to its process group reaches it alone, as a Ctrl-C would)."""

    def __init__(self, argv: list[str], cwd: Path, env: dict[str, str]) -> None:
        self.out, self.err = cwd / "stdout.txt", cwd / "stderr.txt"
        with open(self.out, "w") as out, open(self.err, "w") as err:
            self.process = subprocess.Popen(
                [sys.executable, *argv],
                cwd=cwd,
                env=env,
                stdout=out,
                stderr=err,
                start_new_session=True,
                preexec_fn=sigint_by_default,
            )

    def wait_for(self, condition: Callable[[], bool], what: str, timeout: float = 240.0) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if self.process.poll() is not None:
                pytest.fail(f"the command ended (status {self.process.returncode}) before {what}:\n{self.err.read_text()}")
            if time.monotonic() > deadline:
                self.process.kill()
                pytest.fail(f"no {what} after {timeout} s:\n{self.err.read_text()}")
            time.sleep(0.2)

    def interrupt(self, group: bool, signum: int = signal.SIGINT) -> tuple[int, float, set[tuple[int, int]]]:
        """SIGINT to the command's process group (Ctrl-C in a terminal) or to its process alone; its exit status and time."""
        snapshot = _descendants(self.process.pid)
        sent = time.monotonic()
        if group:
            os.killpg(self.process.pid, signum)
        else:
            self.process.send_signal(signum)
        try:
            code = self.process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(self.process.pid, signal.SIGKILL)
            code = self.process.wait()
        return code, time.monotonic() - sent, snapshot

    def stop(self, group: bool, resume_hint: str, signum: int = signal.SIGINT) -> list[str]:
        """Interrupt the command; what went wrong (the test adds its own checks before asserting that nothing did)."""
        code, seconds, snapshot = self.interrupt(group, signum)
        expected, word = (143, "terminated") if signum == signal.SIGTERM else (130, "interrupted")
        # let the processes that got SIGKILL die before looking for them
        deadline = time.monotonic() + 2.0
        while _still_alive(snapshot, self.process.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = _still_alive(snapshot, self.process.pid)
        for pid in left:  # clean up after a failure
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        err = self.err.read_text()
        last = err.strip().splitlines()[-1] if err.strip() else ""
        problems = [
            f"exit status {code}, not {expected}" if code != expected else "",
            f"took {seconds:.1f} s to stop" if seconds >= STOP_WITHIN else "",
            f"processes left behind: {left}" if left else "",
            "a traceback" if "Traceback" in err else "",
            "" if word in last and resume_hint in last else f"the last line does not say how to go on: {last!r}",
        ]
        return [p for p in problems if p] + ([f"its stderr:\n{err}"] if any(problems) else [])


def _finish(argv: list[str], cwd: Path, site: Path) -> subprocess.CompletedProcess:
    done = subprocess.run([sys.executable, *argv], cwd=cwd, env=_env(site, None), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done


def _records(checkpoint: Path) -> list[dict]:
    return [json.loads(line) for line in checkpoint.read_text().splitlines()]


def _has_run_record(checkpoint: Path) -> bool:
    return checkpoint.exists() and b'"type": "run"' in checkpoint.read_bytes()


def _error_records(checkpoint: Path) -> list[str]:
    # an interrupt leaves no failed run: the runs it cut short are not recorded at all
    return [f"a failed run recorded: {r}" for r in _records(checkpoint)[1:] if r.get("error")]


@pytest.mark.parametrize(
    "group, signum",
    [(True, signal.SIGINT), (False, signal.SIGINT), (False, signal.SIGTERM)],
    ids=["ctrl-c", "sigint-to-the-command", "sigterm-to-the-command"],
)
def test_tune_stops_on_ctrl_c_and_resumes(tmp_path, site, group, signum):
    output = tmp_path / "study"
    argv = ["-m", "sb3_tocla.tuning", "--algo", "TOCLA", "--env", "MountainCarContinuous-v0", "--output", str(output),
            "--population", "2", "--tournament", "2", "--generations", "2", "--episodes", "2", "--repeats", "1",
            "--workers", "2", "--fixed-kwargs", TINY, "--env-kwargs", '{"max_episode_steps": 50}',
            "--verbose", "0"]  # fmt: skip
    checkpoint = output / "checkpoint.jsonl"
    command = Command(argv, tmp_path, _env(site, 0.02))
    command.wait_for(lambda: _has_run_record(checkpoint), "finished run")
    problems = command.stop(group, "--resume", signum)
    problems += _error_records(checkpoint)
    problems += ["a result.json"] if (output / "result.json").exists() else []
    assert not problems, "\n".join(problems)
    before = checkpoint.read_bytes()

    _finish([*argv, "--resume"], tmp_path, site)
    assert checkpoint.read_bytes().startswith(before)  # resumed: the runs that finished were not run again
    assert json.loads((output / "result.json").read_text())["stop_reason"] == "generations"


@pytest.mark.parametrize("workers", [1, 2], ids=["one-study-at-a-time", "studies-in-parallel"])
def test_optimise_stops_on_ctrl_c_and_resumes(tmp_path, site, workers):
    # smoke: one study per algorithm, one run per genome; with 2 workers, 2 studies at a time (and one
    # study more than the workers, which must not start after the interrupt)
    output = tmp_path / "experiment"
    algos = ["AC", "CACLA", "FAC"][: workers + 1]
    argv = ["-m", "sb3_tocla.experiments", "optimise", "--preset", "smoke", "--algos", *algos, "--output", str(output),
            "--workers", str(workers), *TINY_MODELS, "--verbose", "0"]  # fmt: skip
    checkpoints = {a: output / "optimise" / a / "run_00" / "checkpoint.jsonl" for a in algos}
    running = algos[:workers]
    command = Command(argv, tmp_path, _env(site, 0.01))
    command.wait_for(lambda: all(_has_run_record(checkpoints[a]) for a in running), "finished run in every study")
    problems = command.stop(True, "run the same command again")
    for algo in running:
        problems += _error_records(checkpoints[algo])
    problems += [f"the study of {a} started after the interrupt" for a in algos[workers:] if checkpoints[a].exists()]
    assert not problems, "\n".join(problems)
    before = {a: checkpoints[a].read_bytes() for a in running}

    _finish(argv, tmp_path, site)
    for algo in algos:
        assert (output / "optimise" / algo / "run_00" / "result.json").exists()
    for algo in running:
        assert checkpoints[algo].read_bytes().startswith(before[algo])


@pytest.mark.parametrize(
    "group, signum",
    [(True, signal.SIGINT), (False, signal.SIGTERM), (True, signal.SIGTERM)],
    ids=["ctrl-c", "sigterm", "sigterm-to-the-group"],  # the group's: the pool's workers get it too
)
def test_learn_stops_on_ctrl_c_and_resumes(tmp_path, site, group, signum):
    output = tmp_path / "experiment"
    argv = ["-m", "sb3_tocla.experiments", "learn", "--preset", "smoke", "--algos", "AC", "--output", str(output),
            "--workers", "2", *TINY_MODELS, "--verbose", "0"]  # fmt: skip
    runs = output / "learn" / "AC"
    command = Command(argv, tmp_path, _env(site, 0.02))
    # the pool's two workers have started their runs (a run of 3 slowed episodes takes 12 s)
    command.wait_for(lambda: len(_descendants(command.process.pid)) >= 2, "worker processes")
    time.sleep(3.0)
    problems = command.stop(group, "run the same command again", signum)
    recorded = sorted(p.name for p in runs.iterdir()) if runs.exists() else []
    problems += [f"runs cut short were recorded: {recorded}"] if recorded else []
    assert not problems, "\n".join(problems)

    _finish(argv, tmp_path, site)
    assert sorted(p.name for p in runs.iterdir()) == ["run_00.csv", "run_01.csv"]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_comparison_stops_on_ctrl_c_and_resumes(tmp_path, site, signum):
    output = tmp_path / "comparison"
    argv = ["-m", "sb3_tocla.zoo.comparison", "--output", str(output), "--algos", "tocla", "a2c", "--seeds", "1",
            "--env", "Pendulum-v1", "--steps", "1000", "--eval-freq", "500", "--eval-episodes", "1", "--workers", "2",
            "--budgets", "1000", "--solved-return", "-200"]  # fmt: skip
    logs = [output / "runs" / "seed_0" / f"{algo}.log" for algo in ("tocla", "a2c")]
    command = Command(argv, tmp_path, _env(site, 0.01))
    # both training processes have started training (the Zoo writes its log as it goes)
    command.wait_for(lambda: all(log.exists() and log.stat().st_size > 0 for log in logs), "training runs")
    time.sleep(2.0)
    # SIGTERM (kill, a batch scheduler) to the command alone: its runs' processes, in sessions of their own, die too
    problems = command.stop(signum == signal.SIGINT, "run the same command again", signum)
    seed_0 = output / "runs" / "seed_0"
    problems += ["a run cut short counts as finished"] if list(seed_0.glob("*/run.json")) else []
    problems += ["a run cut short was recorded as failed"] if list(seed_0.glob("*.error.txt")) else []
    assert not problems, "\n".join(problems)

    _finish(argv, tmp_path, site)
    assert len(list(seed_0.glob("*/run.json"))) == 2
    assert (output / "comparison.md").exists()


def test_comparison_on_sigusr1_finishes_the_runs_in_progress_and_starts_no_more(tmp_path, site):
    output = tmp_path / "comparison"
    argv = ["-m", "sb3_tocla.zoo.comparison", "--output", str(output), "--algos", "tocla", "--seeds", "2",
            "--env", "Pendulum-v1", "--steps", "600", "--eval-freq", "300", "--eval-episodes", "1", "--workers", "1",
            "--budgets", "600", "--solved-return", "-200"]  # fmt: skip
    runs = output / "runs"
    command = Command(argv, tmp_path, _env(site, 0.005))
    command.wait_for(lambda: (runs / "seed_0" / "tocla.log").exists(), "the first run")
    time.sleep(1.0)
    command.process.send_signal(signal.SIGUSR1)
    code = command.process.wait(timeout=240)
    err = command.err.read_text()
    assert code == 0, err
    assert "SIGUSR1: no run started after it" in err.strip().splitlines()[-1] and "Traceback" not in err
    assert (runs / "seed_0" / "tocla" / "run.json").exists()  # the run in progress finished and is recorded
    assert not (runs / "seed_1").exists()  # the one queued did not start
    assert (output / "comparison.md").exists()  # the report of what finished
    before = (runs / "seed_0" / "tocla" / "run.json").read_bytes()

    _finish(argv, tmp_path, site)
    assert (runs / "seed_1" / "tocla" / "run.json").exists()
    assert (runs / "seed_0" / "tocla" / "run.json").read_bytes() == before  # not run again
