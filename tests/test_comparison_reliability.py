"""The comparison runner loses no run: a second runner on a folder in use, a runner killed, records
that cannot be read (``run.json``, ``comparison.json``, a run's Zoo files), and report-only commands
on a folder with nothing to report.

The Zoo's training is replaced by a process that writes the files a finished Zoo run leaves (a
Monitor file, ``evaluations.npz``) and then sleeps as long as a test needs it to be in progress: what
is tested is the runner around it, in a fraction of a second a run."""

from __future__ import annotations

import contextlib
import fcntl
import functools
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sb3_tocla.zoo import comparison, layout
from sb3_tocla.zoo import runner as zoo_runner

ENV = "Pendulum-v1"


def setup(output: Path, seeds: int = 1, steps: int = 1000) -> list[str]:
    """The issue's set-up: ``python -m sb3_tocla.zoo.comparison`` + these."""
    return ["--output", str(output), "--env", ENV, "--steps", str(steps), "--eval-freq", "500", "--eval-episodes", "1",
            "--algos", "tocla", "--seeds", str(seeds), "--solved-return", "-200"]  # fmt: skip


def suite(output: Path, seeds: int = 1) -> list[str]:
    return ["--output", str(output), "--suite", "--envs", ENV, "--algos", "tocla", "--seeds", str(seeds), "--no-long-runs"]


SETTINGS = {"env": ENV, "steps": 1000, "eval_freq": 500, "eval_episodes": 1}


def fake_zoo(settings: dict, algo: str, seed: int, output: Path, seconds: float = 0.0) -> list[str]:
    """In place of ``runner._command``: a "Zoo run" that leaves a finished run's files, writes its
    process id beside its log (``<algo>.pid``) and sleeps ``seconds``."""
    folder = layout.run_folder(output, seed, algo)
    log = layout.zoo_log(folder, settings["env"])
    monitor = "#{}\nr,l,t\n" + "".join(f"{-1500 + 100 * k}.0,200,{k + 1}.0\n" for k in range(5))
    code = f"""
import os, time
import numpy as np
os.makedirs({str(log)!r})
with open(os.path.join({str(log)!r}, "0.monitor.csv"), "w") as monitor:
    monitor.write({monitor!r})
results = np.array([[-1200.0], [-1000.0]])
np.savez(os.path.join({str(log)!r}, "evaluations.npz"), timesteps=np.array([500, 1000]), results=results)
print("training", flush=True)
with open({str(folder.parent / f"{algo}.pid.tmp")!r}, "w") as pid:
    pid.write(str(os.getpid()))
os.replace({str(folder.parent / f"{algo}.pid.tmp")!r}, {str(folder.parent / f"{algo}.pid")!r})
time.sleep({seconds})
"""
    return [sys.executable, "-c", code]


def runner(argv: list[str]) -> None:
    """A runner whose runs are in progress for a minute (the process of :func:`start_runner`):
    ``comparison.main(argv)``, or with ``dask`` first on a Dask cluster of its own."""
    zoo_runner._command = functools.partial(fake_zoo, seconds=60.0)
    if argv[0] != "dask":
        comparison.main(argv)
        return
    with dask_cluster() as address:
        comparison.main([*argv[1:], "--dask-scheduler", address])


@contextlib.contextmanager
def dask_cluster():
    """The scheduler's address of a Dask cluster whose one worker is a thread of this process (quick to start)."""
    import distributed

    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=":0") as cluster:
        yield cluster.scheduler_address


@pytest.fixture
def start_runner():
    """Start runners (:func:`runner`) in processes of their own, each once its run of a comparison
    folder is in progress; after the test, end them and their runs' processes."""
    started: list[subprocess.Popen] = []
    zoo_pids: list[int] = []

    def start(argv: list[str], task: Path) -> tuple[subprocess.Popen, int]:
        tests = str(Path(__file__).parent)
        script = f"import sys\nsys.path.insert(0, {tests!r})\nimport {Path(__file__).stem} as t\nt.runner(sys.argv[1:])\n"
        env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": os.pathsep.join(sys.path)}
        command = [sys.executable, "-c", script, *argv]
        process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        started.append(process)
        pid_file = task / "runs" / "seed_0" / "tocla.pid"
        wait_for(pid_file.exists, "the first runner's run", process)
        zoo_pids.append(int(pid_file.read_text()))
        return process, zoo_pids[-1]

    yield start
    for pid in zoo_pids:
        kill(pid)
    for process in started:
        process.kill()
        process.wait()
        process.stdout.close()


def kill(pid: int) -> None:
    with contextlib.suppress(ProcessLookupError):  # it has ended
        os.kill(pid, signal.SIGKILL)


def wait_for(condition, what: str, process: subprocess.Popen | None = None, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if process is not None and process.poll() is not None:
            pytest.fail(f"{what}: the process ended first:\n{process.communicate()[0]}")
        if time.monotonic() > deadline:
            pytest.fail(f"{what}: not within {timeout} s")
        time.sleep(0.05)


def unlocked(path: Path) -> bool:
    with open(path, "a") as stream:
        try:
            fcntl.flock(stream, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
    return True


# ---- item 1: two runners on one folder -----------------------------------------------------------


@pytest.mark.parametrize("in_suite", [False, True], ids=["comparison", "suite"])
def test_a_second_runner_on_a_folder_in_use_is_refused_naming_the_process(tmp_path, start_runner, monkeypatch, in_suite):
    output = tmp_path / "c"
    argv = suite(output) if in_suite else setup(output)
    task = output / ENV if in_suite else output
    first, _ = start_runner(argv, task)
    run, log = task / "runs" / "seed_0" / "tocla", task / "runs" / "seed_0" / "tocla.log"

    monkeypatch.setattr(zoo_runner, "_command", fake_zoo)
    with pytest.raises(SystemExit) as refusal:
        comparison.main(argv)
    message = str(refusal.value)
    assert f"{task} is in use by another runner of the comparison, process {first.pid} on " in message
    # the first runner's run goes on untouched: its folder, its log
    assert (run / f"{ENV}_1" / "evaluations.npz").exists() and log.read_text() == "training\n"
    assert first.poll() is None


def test_a_killed_runner_leaves_no_lock_and_its_run_in_progress_is_left_to_it(tmp_path, start_runner, monkeypatch):
    output = tmp_path / "c"
    first, zoo_pid = start_runner(setup(output), output)
    run, log = output / "runs" / "seed_0" / "tocla", output / "runs" / "seed_0" / "tocla.log"
    first.kill()  # SIGKILL: no clean-up; its Zoo process, in a session of its own, goes on
    first.wait()

    monkeypatch.setattr(zoo_runner, "_command", fake_zoo)
    jobs = [comparison.Job(output, SETTINGS, "tocla", seed) for seed in range(2)]
    with pytest.warns(
        UserWarning, match=re.escape(f"{ENV} tocla seed 0: left to the process that runs it, its log {log} is held")
    ):
        assert comparison.run_jobs(jobs, verbose=0) == 0  # the folder's lock went with the runner
    assert (run / f"{ENV}_1" / "evaluations.npz").exists() and log.read_text() == "training\n"
    assert not (run / "run.json").exists()
    assert (output / "runs" / "seed_1" / "tocla" / "run.json").exists()  # the other run ran

    # once that process has ended, its run (never recorded) is run again
    kill(zoo_pid)
    wait_for(lambda: unlocked(log), "the end of the orphaned run")
    assert comparison.run_jobs(jobs, verbose=0) == 0
    assert json.loads((run / "run.json").read_text())["seed"] == 0


def test_a_dask_runner_holds_its_folder_and_a_run_going_on_a_worker_is_left_to_it(tmp_path, start_runner, monkeypatch):
    output = tmp_path / "c"
    first, _ = start_runner(["dask", *setup(output)], output)
    monkeypatch.setattr(zoo_runner, "_command", fake_zoo)
    log = output / "runs" / "seed_0" / "tocla.log"
    with dask_cluster() as address:
        refusal = f"{output} is in use by another runner of the comparison, process {first.pid}"
        with pytest.raises(SystemExit, match=re.escape(refusal)):
            comparison.main([*setup(output), "--dask-scheduler", address])
        # the runner gone (as after a Ctrl-C), its run goes on: the next runner's worker leaves it to it
        first.kill()
        first.wait()
        with pytest.warns(UserWarning, match="seed 0: left to the process that runs it"):
            comparison.main([*setup(output, seeds=2), "--dask-scheduler", address])
    assert log.read_text() == "training\n"
    assert (output / "runs" / "seed_1" / "tocla" / "run.json").exists()


# ---- item 2: a run.json that cannot be read --------------------------------------------------------

BROKEN = {
    "truncated": lambda path: os.truncate(path, 40),
    "garbage": lambda path: path.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00binary"),
}


@pytest.mark.parametrize("how", list(BROKEN))
def test_a_run_whose_record_cannot_be_read_runs_again_and_its_file_is_kept(tmp_path, monkeypatch, capsys, how):
    monkeypatch.setattr(zoo_runner, "_command", fake_zoo)
    output = tmp_path / "c"
    argv = setup(output)
    comparison.main(argv)
    record = output / "runs" / "seed_0" / "tocla" / "run.json"
    BROKEN[how](record)
    broken = record.read_bytes()
    capsys.readouterr()

    with pytest.warns(
        UserWarning, match=re.escape(str(record)) + " cannot be read .*: the run is not finished and runs again"
    ):
        comparison.main(argv)
    assert "already finished" not in capsys.readouterr().out
    assert json.loads(record.read_text())["seed"] == 0
    (aside,) = (output / "runs" / "seed_0").glob("tocla.run.json.broken-*")
    assert aside.read_bytes() == broken
    assert "| TOCLA | 1 |" in (output / "comparison.md").read_text()


def _break(path: Path, how: str) -> None:
    if path.suffix == ".json":
        BROKEN[how](path)
    elif path.suffix == ".csv":
        path.write_bytes(b"\xff\xfe garbage" if how == "garbage" else b"#{}\nr,l,t\n-1500.0,20")
    elif how == "truncated":
        os.truncate(path, 40)
    else:
        path.write_bytes(b"\x00\x01 not a zip")


@pytest.mark.parametrize("how", list(BROKEN))
@pytest.mark.parametrize("name", ["run.json", f"{ENV}_1/0.monitor.csv", f"{ENV}_1/evaluations.npz"])
def test_the_report_names_a_file_it_cannot_read(tmp_path, monkeypatch, name, how):
    monkeypatch.setattr(zoo_runner, "_command", fake_zoo)
    output = tmp_path / "c"
    comparison.main(setup(output, seeds=2))
    path = output / "runs" / "seed_1" / "tocla" / name
    _break(path, how)
    with pytest.warns(UserWarning, match=re.escape(str(path)) + " .*: the run is left out of the report"):
        comparison.main([*setup(output), "--report-only"])
    assert "| TOCLA | 1 |" in (output / "comparison.md").read_text()
    # with no run left to report: a refusal, no traceback
    _break(output / "runs" / "seed_0" / "tocla" / name, how)
    with pytest.warns(UserWarning, match="left out of the report"), pytest.raises(SystemExit, match="no finished run in"):
        comparison.report(output, solved_return=-200.0)


def test_the_suite_report_names_a_record_it_cannot_read(tmp_path, monkeypatch):
    from sb3_tocla.zoo import suite_report

    monkeypatch.setattr(zoo_runner, "_command", fake_zoo)
    # the aggregates over tasks (seconds of bootstrap) are not what is tested here
    monkeypatch.setattr(suite_report, "_aggregates", lambda *args: ({}, None, []))
    output = tmp_path / "s"
    comparison.main(suite(output, seeds=2))
    path = output / ENV / "runs" / "seed_1" / "tocla" / "run.json"
    os.truncate(path, 40)
    with pytest.warns(UserWarning, match=re.escape(f"{path} cannot be read")):
        comparison.main(["--output", str(output), "--suite", "--envs", ENV, "--report-only"])
    assert "| TOCLA | 1 |" in (output / ENV / "comparison.md").read_text()
    assert json.loads((output / "summary.json").read_text())["tasks"][ENV]["tocla"]["seeds"] == [0]


# ---- item 3: a comparison.json that cannot be read -------------------------------------------------


def test_a_comparison_record_that_cannot_be_read_is_rebuilt_from_the_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(zoo_runner, "_command", fake_zoo)
    output = tmp_path / "c"
    argv = setup(output, seeds=2)
    comparison.main(argv)
    path = output / "comparison.json"
    settings = json.loads(path.read_text())
    os.truncate(path, 20)
    capsys.readouterr()

    with pytest.warns(
        UserWarning, match=re.escape(str(path)) + " cannot be read .*: rebuilt from the settings its 2 finished runs record"
    ):
        comparison.main(argv)
    assert "2 runs already finished: skipped" in capsys.readouterr().out
    assert json.loads(path.read_text()) == settings
    assert len(list(output.glob("comparison.json.broken-*"))) == 1
    # the same with --report-only; and the rebuilt settings are checked as the file's were
    path.write_bytes(b"\xff\xfe\x00")
    with pytest.warns(UserWarning, match="rebuilt from the settings"):
        comparison.main([*argv, "--report-only"])
    assert json.loads(path.read_text()) == settings
    with pytest.raises(SystemExit, match="holds a comparison with other settings: steps=1000 \\(asked 2000\\)"):
        comparison.main(setup(output, seeds=2, steps=2000))


def test_a_comparison_record_that_cannot_be_read_and_no_run_to_rebuild_it_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(zoo_runner, "_command", fake_zoo)
    output = tmp_path / "c"
    output.mkdir()
    path = output / "comparison.json"
    path.write_text('{\n  "env": "Pendu')
    for extra in ([], ["--report-only"]):
        with pytest.raises(
            SystemExit, match=re.escape(str(path)) + " cannot be read .*no finished run records its settings: delete it"
        ):
            comparison.main([*setup(output), *extra])
    assert not (output / "runs").exists()
    # runs that record different settings: which is the comparison's cannot be told
    for seed, steps in enumerate((1000, 2000)):
        (output / "runs" / f"seed_{seed}" / "tocla").mkdir(parents=True)
        (output / "runs" / f"seed_{seed}" / "tocla" / "run.json").write_text(json.dumps({**SETTINGS, "steps": steps}))
    with pytest.raises(SystemExit, match="its finished runs record different settings: restore it"):
        comparison.main([*setup(output), "--report-only"])


# ---- item 4: --suite --report-only with nothing to report ------------------------------------------


@pytest.mark.parametrize("wall_clock", [False, True], ids=["suite", "wall-clock"])
def test_the_suite_report_only_with_nothing_to_report_is_refused(tmp_path, wall_clock):
    argv = ["--suite", "--report-only", *(["--wall-clock"] if wall_clock else [])]
    missing = tmp_path / "missing"
    with pytest.raises(SystemExit, match=re.escape(f"no comparison in {missing}: run it first")):
        comparison.main(["--output", str(missing), *argv])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(SystemExit, match=re.escape(f"no comparison in {empty}: run it first")):
        comparison.main(["--output", str(empty), *argv])
    # a comparison started, none of its runs finished
    task = empty / "Hopper-v5"
    (task / "runs" / "seed_0" / "tocla").mkdir(parents=True)
    (task / "comparison.json").write_text(json.dumps({**SETTINGS, "env": "Hopper-v5"}))
    with pytest.raises(SystemExit, match=re.escape(f"no finished run in {empty}")):
        comparison.main(["--output", str(empty), *argv])
    assert not list(empty.glob("*.md")) and not (task / "comparison.md").exists()


def test_the_fake_zoo_leaves_what_the_report_reads(tmp_path, monkeypatch):
    # the tests above rest on it: a finished run of the fake is read as a Zoo run is
    monkeypatch.setattr(zoo_runner, "_command", fake_zoo)
    assert comparison.run_all(tmp_path, ["tocla"], [0], SETTINGS, verbose=0) == 0
    run = comparison.load_run(tmp_path, 0, "tocla", ENV)
    assert run["eval_steps"].tolist() == [500, 1000] and np.allclose(run["eval_returns"], [-1200.0, -1000.0])
    assert run["curve"].steps[-1] == 1000
