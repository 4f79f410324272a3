"""How the commands stop what they started (sb3_tocla.tuning.commands): child processes, a process pool, and
gega.run calls in threads on an executor the command does not own (a Dask cluster's)."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import pytest
from gymnasium.envs.classic_control.continuous_mountain_car import Continuous_MountainCarEnv

from sb3_tocla.experiments.layout import optimise_run_dir
from sb3_tocla.experiments.optimise import run_optimisation
from sb3_tocla.experiments.presets import PRESETS
from sb3_tocla.tuning.commands import (
    EXIT_INTERRUPTED,
    EXIT_TERMINATED,
    ChildProcesses,
    Terminated,
    ignore_sigint,
    interrupted,
    stop_signals,
    terminate_pool,
)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the process table from /proc")
def test_child_processes_stop_at_once_and_none_starts_after():
    children = ChildProcesses()
    codes = []
    sleeper = [sys.executable, "-c", "import os, time; print(os.getpid(), flush=True); time.sleep(60)"]
    read, write = os.pipe()
    thread = threading.Thread(target=lambda: codes.append(children.run(sleeper, stdout=write)))
    thread.start()
    pid = int(os.fdopen(read).readline())
    started = time.monotonic()
    children.stop()
    thread.join(10)
    os.close(write)
    assert codes == [None] and time.monotonic() - started < 5
    assert not _alive(pid)
    assert children.run(sleeper) is None  # nothing starts once stopped
    assert children.run([sys.executable, "-c", "pass"]) is None


def _sleep(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def test_closed_child_processes_start_none_and_let_the_running_finish():
    closed = threading.Event()
    children = ChildProcesses(closed=closed)
    codes = []
    sleeper = [sys.executable, "-c", "print('started', flush=True); import time; time.sleep(1)"]
    read, write = os.pipe()
    thread = threading.Thread(target=lambda: codes.append(children.run(sleeper, stdout=write)))
    thread.start()
    assert os.fdopen(read).readline() == "started\n"  # it runs
    os.close(write)
    closed.set()
    assert children.closed and not children.stopped
    assert children.run([sys.executable, "-c", "raise SystemExit(3)"]) is None  # not started
    thread.join(30)
    assert codes == [0]  # the one running went on to its end


def _wait_for(condition, seconds: float = 5.0) -> bool:
    deadline = time.monotonic() + seconds
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)
    return condition()


def test_stop_signals_turn_sigterm_into_an_interrupt_and_sigusr1_into_a_drain_and_put_the_handlers_back(capsys):
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGUSR1)
    drain = threading.Event()
    with pytest.raises(Terminated) as error_info, stop_signals(drain):
        os.kill(os.getpid(), signal.SIGUSR1)
        assert _wait_for(drain.is_set)
        os.kill(os.getpid(), signal.SIGTERM)
        _wait_for(lambda: False, 5.0)  # the handler raises in this loop
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGUSR1)) == before
    assert isinstance(error_info.value, KeyboardInterrupt)  # the commands' Ctrl-C path stops on it
    assert interrupted("cmd", "go on", error_info.value) == EXIT_TERMINATED == 143
    assert interrupted("cmd", "go on", KeyboardInterrupt()) == EXIT_INTERRUPTED == 130
    assert capsys.readouterr().err.splitlines() == ["cmd: terminated: go on", "cmd: interrupted: go on"]


def _handlers() -> tuple[bool, bool]:
    return signal.getsignal(signal.SIGINT) is signal.SIG_IGN, signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_a_forked_pool_worker_ignores_ctrl_c_and_dies_on_sigterm():
    # the command's SIGTERM handler raises in its main thread; a forked worker that kept it would raise
    # inside a task instead of ending, and outlive a command that stops its pool with SIGTERM
    with stop_signals():
        pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork"), initializer=ignore_sigint)
        try:
            assert pool.submit(_handlers).result(timeout=60) == (True, True)
        finally:
            pool.shutdown()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads the process table from /proc")
def test_terminate_pool_does_not_wait_for_its_tasks():
    pool = ProcessPoolExecutor(2)
    pids = {pool.submit(_sleep, 0.0).result()}
    future = pool.submit(_sleep, 60.0)
    time.sleep(0.5)
    manager = pool._executor_manager_thread
    started = time.monotonic()
    terminate_pool(pool)
    took = time.monotonic() - started
    assert took < 5, f"terminate_pool took {took:.1f} s"
    # the manager thread fails the running task's future once it sees the worker dead: waited for
    assert manager is not None and not manager.is_alive(), "terminate_pool did not wait for the manager thread"
    assert future.done(), f"the running task was left {future._state} after {took:.1f} s"
    assert not any(_alive(pid) for pid in pids), "a worker is still alive"


@pytest.mark.slow
def test_studies_on_an_executor_of_others_stop_on_ctrl_c(tmp_path, monkeypatch, keyboard_interrupt_on_sigint):
    # gega.run in threads, on an executor the command does not own (a thread pool standing in for a Dask
    # cluster's): a Ctrl-C reaches the main thread alone, and must stop them all, recording nothing cut short
    step = Continuous_MountainCarEnv.step

    def slow_step(self, action):
        time.sleep(0.01)  # a study of the smoke preset: 20 s
        return step(self, action)

    monkeypatch.setattr(Continuous_MountainCarEnv, "step", slow_step)
    algos = ["AC", "CACLA"]
    checkpoints = [optimise_run_dir(tmp_path, a, 0) / "checkpoint.jsonl" for a in algos]
    main = threading.main_thread().ident
    sent = []

    def ctrl_c_once_both_studies_ran_a_genome() -> None:
        while not all(c.exists() and b'"type": "run"' in c.read_bytes() for c in checkpoints):
            time.sleep(0.1)
        sent.append(time.monotonic())
        signal.pthread_kill(main, signal.SIGINT)

    threading.Thread(target=ctrl_c_once_both_studies_ran_a_genome, daemon=True).start()
    cluster = ThreadPoolExecutor(2)
    with pytest.raises(KeyboardInterrupt):
        run_optimisation(tmp_path, algos, PRESETS["smoke"], {a: {} for a in algos}, executor=cluster, verbose=0)
    assert time.monotonic() - sent[0] < 10, "the studies ran on after Ctrl-C"
    recorded = [c.read_bytes() for c in checkpoints]
    cluster.shutdown()  # its threads run on to the end of the runs they had: their results go nowhere
    assert [c.read_bytes() for c in checkpoints] == recorded
    for checkpoint in checkpoints:
        records = [json.loads(line) for line in checkpoint.read_text().splitlines()[1:]]
        assert not [r for r in records if r.get("error")]
        assert not (checkpoint.parent / "result.json").exists(), "a study ran on to its end after Ctrl-C"


@pytest.mark.parametrize(
    "module, argv",
    [
        ("sb3_tocla.tuning.cli", []),
        ("sb3_tocla.experiments.cli", []),
        ("sb3_tocla.experiments.cli", ["optimise"]),
        ("sb3_tocla.experiments.cli", ["learn"]),
        ("sb3_tocla.zoo.comparison", []),
    ],
)
def test_every_command_help_says_what_ctrl_c_does(module, argv, capsys):
    import importlib

    with pytest.raises(SystemExit) as exit_info:
        importlib.import_module(module).build_parser().parse_args([*argv, "--help"])
    assert exit_info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "Ctrl-C stops" in text and "exit status 130" in text and "the same command" in text
    assert "SIGTERM too, 143" in text
