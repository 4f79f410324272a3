"""What a long, expensive study needs around its crash safety: nothing finished lost or re-run,
nothing hanging, every error naming the file, line or setting at fault."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import distributed
import numpy as np
import pytest
from conftest import sigint_by_default
from gega_problems import (
    RELEASE,
    box_genes,
    dozing,
    dying,
    hanging,
    noisy_run,
    refusing,
    rosenbrock,
    study,
)

import gega

TESTS = Path(__file__).parent
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]), OMP_NUM_THREADS="1")


def history(result):
    return [(e["index"], e["genome"], e["fitness"], e["seeds"], e["reused_from"]) for e in result.evaluations]


def trajectory(result):
    """What the GA decided: all but the seeds and results of each run."""
    decisions = [(e["index"], e["genome"], e["fitness"], e["reused_from"], e["accepted"]) for e in result.evaluations]
    return dict(decisions=decisions, generations=result.generations)


def runs_missing(result, full):
    """How many runs of ``full`` ``result`` has no record of."""
    return sum(len(f["seeds"]) - len(e["seeds"]) for e, f in zip(result.evaluations, full.evaluations, strict=True))


def failures(result):
    """Each candidate's fitness and whether it failed: what a study of hanging or dying runs must share with refusing."""
    return [(e["index"], e["genome"], e["fitness"], bool(e["errors"])) for e in result.evaluations]


# ---- unreadable lines in a checkpoint ------------------------------------------------------------


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished study and the lines of its checkpoint."""
    path = tmp_path_factory.mktemp("finished") / "full.jsonl"
    result = study(path, generations=20)
    return result, path.read_bytes().splitlines(keepends=True)


BAD_LINES = {
    "a line cut short": b'{"type": "run", "candidate": 3, "rep\n',
    "binary garbage": b"\xff\xfe\x00\x81 garbage\n",
    "a run of no shape": b'{"type": "run"}\n',
    "a JSON list": b"[1, 2]\n",
    "a JSON string": b'"run"\n',
    "an unknown type": b'{"type": "note", "text": "hello"}\n',
    "a negative candidate": b'{"type": "fitness", "candidate": -1, "fitness": 1.0}\n',
    "a fitness that is text": b'{"type": "fitness", "candidate": 2, "fitness": "0.5"}\n',
}


@pytest.mark.parametrize("bad", list(BAD_LINES.values()), ids=list(BAD_LINES))
@pytest.mark.parametrize("where", [1 / 3, 2 / 3])
def test_unreadable_line_is_skipped_with_a_warning_and_the_rest_kept(tmp_path, finished, bad, where):
    """A line in the middle that cannot be read costs at most its own record, with a warning naming it."""
    full, lines = finished
    path = tmp_path / "c.jsonl"
    k = int(len(lines) * where)
    path.write_bytes(b"".join(lines[:k]) + bad + b"".join(lines[k + 1 :]))
    pattern = re.escape(f"{path}, line {k + 1} skipped")
    with pytest.warns(UserWarning, match=pattern) as warned:
        loaded = gega.load_result(path)
    assert [w.category.__name__ for w in warned] == ["CheckpointWarning"]
    # a run record lost with its genome's fitness recorded is not run again: only the result lacks it
    assert trajectory(loaded) == trajectory(full) and runs_missing(loaded, full) <= 1
    with pytest.warns(UserWarning, match=pattern):
        resumed = study(path, resume=True, generations=20)
    assert trajectory(resumed) == trajectory(full) and runs_missing(resumed, full) == runs_missing(loaded, full)
    after = path.read_bytes().splitlines(keepends=True)
    # the bad line is left where it was, and at most the record it replaced is made again (a fitness line)
    assert after[: len(lines)] == [*lines[:k], bad, *lines[k + 1 :]]
    assert len(after) - len(lines) <= 1


@pytest.mark.parametrize("last", [b'{"type": "fitness", "cand', b"\x00\x00\x00\n", b'{"type": "run", "candidate": 5\n'])
def test_partial_last_line_is_dropped_silently(tmp_path, finished, last):
    full, lines = finished
    path = tmp_path / "c.jsonl"
    path.write_bytes(b"".join(lines[:-3]) + last)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        resumed = study(path, resume=True, generations=20)
    assert history(resumed) == history(full)
    kept = b"".join(lines[:-3])
    assert path.read_bytes().startswith(kept)
    assert all(json.loads(line) for line in path.read_bytes()[len(kept) :].splitlines())  # the partial line is gone


def test_unreadable_header_before_records_is_refused_and_left_as_is(tmp_path, finished):
    _, lines = finished
    for header in (b"\xff\xfe garbage\n", b'{"type": "header", "format": 1}\n', b'{"type": "header", "format": 7}\n'):
        path = tmp_path / "c.jsonl"
        content = header + b"".join(lines[1:])
        path.write_bytes(content)
        for resume in (True, False):
            with pytest.raises(ValueError, match=re.escape(f"{path}, line 1")):
                study(path, resume=resume, generations=20)
        with pytest.raises(ValueError, match=re.escape(f"{path}, line 1")):
            gega.load_result(path)
        assert path.read_bytes() == content
    # settings that make no GA: a resume names them as differing, a load names the line
    path.write_bytes(json.dumps(json.loads(lines[0]) | {"settings": {"size": 8}}).encode() + b"\n" + b"".join(lines[1:]))
    with pytest.raises(ValueError, match=re.escape(f"{path}, line 1: the header's settings make no GEGA")):
        gega.load_result(path)
    with pytest.raises(gega.CheckpointMismatchError, match=re.escape("settings.size: 8 in the checkpoint, absent now")):
        study(path, resume=True, generations=20)


# ---- a checkpoint cut while its header was written -----------------------------------------------


@pytest.mark.parametrize("cut", [0, 1, 10, 17, 60, -1], ids=lambda c: f"cut{c}")
@pytest.mark.parametrize("resume", [True, False])
def test_checkpoint_cut_in_its_header_starts_anew(tmp_path, finished, cut, resume):
    """Empty, or part of the header line and nothing else: no finished work, so the study starts anew."""
    full, lines = finished
    header = lines[0]
    path = tmp_path / "c.jsonl"
    path.write_bytes(header[:cut] if cut >= 0 else header.rstrip(b"\n"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = study(path, resume=resume, generations=20)
    assert history(result) == history(full)
    assert path.read_bytes().splitlines(keepends=True)[0] == header


def test_a_file_that_is_no_checkpoint_is_refused_and_left_as_is(tmp_path):
    path = tmp_path / "notes.txt"
    for content in (b"my notes", b"my notes\nmore notes\n", b'{"a": 1}\n'):
        path.write_bytes(content)
        for resume in (True, False):
            with pytest.raises((ValueError, FileExistsError), match=re.escape(str(path))):
                study(path, resume=resume, generations=2)
        assert path.read_bytes() == content


# ---- a settings mismatch names each setting ------------------------------------------------------


def test_mismatch_names_each_differing_setting_with_both_values(tmp_path):
    def run(resume, population=10, sigma=0.4, metadata=None):
        genes = box_genes(2, -1.0, 1.0, sigma=sigma)
        ga = gega.GEGA(genes, population_size=population, generations=2, seed=0)
        return gega.run(ga, rosenbrock, checkpoint=tmp_path / "c.jsonl", resume=resume, metadata=metadata, verbose=0)

    run(False, metadata={"env": "A", "budget": {"episodes": 3}})
    with pytest.raises(gega.CheckpointMismatchError) as error:
        run(True, population=8, sigma=0.3, metadata={"budget": {"episodes": 4}, "algo": "TOCLA"})
    message = str(error.value)
    assert str(tmp_path / "c.jsonl") in message
    for expected in (
        "settings.population_size: 10 in the checkpoint, 8 now",
        "settings.genes[0].sigma: 0.4 in the checkpoint, 0.3 now",
        "settings.genes[1].sigma: 0.4 in the checkpoint, 0.3 now",
        "metadata.budget.episodes: 3 in the checkpoint, 4 now",
        "metadata.env: 'A' in the checkpoint, absent now",
        "metadata.algo: absent in the checkpoint, 'TOCLA' now",
    ):
        assert expected in message
    assert "settings.generations" not in message and "seed" not in message

    # a whole value against none: both in full
    def other(resume, metadata):
        ga = gega.GEGA(box_genes(2, -1.0, 1.0), population_size=4, generations=2, seed=0)
        return gega.run(ga, rosenbrock, checkpoint=tmp_path / "m.jsonl", resume=resume, metadata=metadata, verbose=0)

    other(False, None)
    with pytest.raises(gega.CheckpointMismatchError, match=r"\(metadata: None in the checkpoint, \{'env': 'B'\} now\)"):
        other(True, {"env": "B"})


# ---- fitness values that are no finite real number -----------------------------------------------

BAD_VALUES = [-math.inf, math.inf, math.nan, np.float64(-math.inf), "0.5", None, True, np.bool_(False), [0.5]]


def bad_above(value, minimise):
    def fitness(genome):
        if genome["x0"] > 0.5:
            return value
        return rosenbrock(genome) if minimise else -rosenbrock(genome)

    return fitness


@pytest.mark.parametrize("minimise", [True, False])
@pytest.mark.parametrize("value", BAD_VALUES, ids=repr)
def test_a_fitness_that_is_no_finite_real_number_is_a_failure(value, minimise):
    ga = gega.GEGA(box_genes(2, 0.0, 1.0), population_size=6, generations=20, minimise=minimise, seed=0)
    result = gega.run(ga, bad_above(value, minimise), verbose=0)
    worst = math.inf if minimise else -math.inf
    bad = [e for e in result.evaluations if e["genome"]["x0"] > 0.5 and e["reused_from"] is None]
    assert bad and all(e["fitness"] == worst for e in bad)
    assert all(len(e["errors"]) == 1 and ("finite" in e["errors"][0] or "real number" in e["errors"][0]) for e in bad)
    assert all(math.isfinite(e["fitness"]) and not e["errors"] for e in result.evaluations if e["genome"]["x0"] <= 0.5)
    assert math.isfinite(result.best_fitness) and result.best_genome["x0"] <= 0.5


@pytest.mark.parametrize("value", [-math.inf, math.nan, "0.5", None, True], ids=repr)
def test_a_combine_that_gives_no_finite_real_number_is_a_failure(tmp_path, value):
    def combine(results):
        return value if np.mean(results) > 1.0 else float(np.mean(results))

    def run(genome, seed):
        return rosenbrock(genome)

    fitness = gega.FitnessByApproximation(run, combine, repeats=2)
    ga = gega.GEGA(box_genes(2, -1.0, 1.0), population_size=6, generations=10, seed=0)
    result = gega.run(ga, fitness, checkpoint=tmp_path / "c.jsonl", verbose=0)
    bad = [e for e in result.evaluations if e["reused_from"] is None and np.mean(e["results"]) > 1.0]
    assert bad and all(e["fitness"] == math.inf and e["errors"][0].startswith("combine: ") for e in bad)
    assert result.best_fitness <= 1.0
    assert gega.load_result(tmp_path / "c.jsonl").evaluations == result.evaluations


def test_the_core_counts_a_non_finite_fitness_as_the_worst():
    for minimise in (True, False):
        ga = gega.GEGA(box_genes(2, 0.0, 1.0), population_size=4, minimise=minimise, seed=0)
        for c, value in zip(ga.ask(), [-math.inf, math.inf, math.nan, 1.0], strict=True):
            ga.tell(c.index, value)
        assert ga.best.fitness == 1.0 and ga.stats[0]["failed"] == 3


# ---- a run that hangs ----------------------------------------------------------------------------


needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="looks at processes through /proc")


def descendants(pid):
    """The processes under ``pid`` (Linux: from /proc)."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def alive(pids):
    """Those of ``pids`` still running (a zombie is not)."""
    running = set()
    for pid in pids:
        try:
            if (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
                running.add(pid)
        except OSError:
            pass
    return running


def wait_for(condition, seconds):
    deadline = time.monotonic() + seconds
    while not condition():
        assert time.monotonic() < deadline, "waited in vain"
        time.sleep(0.05)


@needs_proc
@pytest.mark.parametrize("workers, batch, generations", [(1, 1, 6), (2, 3, 9)], ids=["one worker", "two workers, batch 3"])
def test_a_hanging_run_times_out_and_its_worker_is_replaced(workers, batch, generations):
    """The hung runs fail, their workers are killed, the runs they took down with them run again."""
    before = descendants(os.getpid())

    def ga():
        return gega.GEGA(box_genes(2, 0.0, 1.0), population_size=6, generations=generations, batch=batch, seed=0)

    started = time.monotonic()
    result = gega.run(ga(), hanging, workers=workers, timeout=3.0, verbose=0)
    assert time.monotonic() - started < 60
    timed_out = [e for e in result.evaluations if e["errors"]]
    assert [e["index"] for e in timed_out] == [2, 5]
    assert all(e["errors"] == ["timed out: the run took longer than timeout=3.0 s"] for e in timed_out)
    assert all(e["wall_time"] >= 3.0 for e in timed_out)
    assert failures(result) == failures(gega.run(ga(), refusing, workers=2, verbose=0))
    wait_for(lambda: not alive(descendants(os.getpid()) - before), 10)


def test_a_hanging_run_of_an_executor_is_cancelled():
    """Threads cannot be killed: the run is recorded as failed, its thread is left to finish."""
    RELEASE.clear()

    def ga():
        return gega.GEGA(box_genes(2, 0.0, 1.0), population_size=6, generations=6, seed=0)

    with ThreadPoolExecutor(4) as threads:
        try:
            result = gega.run(ga(), hanging, executor=threads, workers=2, timeout=1.0, verbose=0)
        finally:
            RELEASE.set()  # the hung threads go on, to their end: leaving the with block waits for them
    assert failures(result) == failures(gega.run(ga(), refusing, verbose=0))
    timed_out = [e["errors"] for e in result.evaluations if e["errors"]]
    assert timed_out == [["timed out: the run took longer than timeout=1.0 s"]] * 2


def test_a_hanging_run_on_dask_is_cancelled():
    def ga():
        return gega.GEGA(box_genes(2, 0.0, 1.0), population_size=2, tournament_size=2, generations=0, seed=2)

    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    with cluster, distributed.Client(cluster) as client:
        client.run(sys.path.insert, 0, str(TESTS))  # the workers import the test problems
        started = time.monotonic()
        result = gega.run(ga(), dozing, executor=client.get_executor(), workers=2, timeout=2.0, verbose=0)
        assert time.monotonic() - started < 6.0  # the dozing run was not waited for
    assert [e["errors"] for e in result.evaluations] == [[], ["timed out: the run took longer than timeout=2.0 s"]]
    assert failures(result) == failures(gega.run(ga(), refusing, verbose=0))


@pytest.mark.parametrize("timeout", [0, -1.0, math.inf, math.nan, "5", True])
def test_a_bad_timeout_is_refused(timeout):
    ga = gega.GEGA(box_genes(2, 0.0, 1.0), population_size=4, generations=1, seed=0)
    with pytest.raises(ValueError, match="timeout must be a number of seconds > 0, or None"):
        gega.run(ga, rosenbrock, timeout=timeout, verbose=0)


def test_a_fitness_that_cannot_go_to_a_process_is_refused_where_one_is_needed():
    def ga():
        return gega.GEGA(box_genes(2, 0.0, 1.0), population_size=4, generations=1, seed=0)

    local = lambda genome: rosenbrock(genome)  # noqa: E731 -- a lambda is what cannot be pickled
    with pytest.raises(ValueError, match="workers=2 runs the fitness in worker processes, but it cannot be pickled"):
        gega.run(ga(), local, workers=2, verbose=0)
    with pytest.raises(ValueError, match="workers=1 with a timeout runs the fitness in worker processes, but it cannot"):
        gega.run(ga(), local, timeout=10.0, verbose=0)
    # with one worker and no timeout it runs in this process, as it always did
    assert gega.run(ga(), local, verbose=0).stop_reason == "generations"


# ---- a dying worker, whatever the number of workers ----------------------------------------------


def test_one_worker_records_a_dying_run_like_two(tmp_path):
    """workers=1 runs a fitness from a module in a worker process: its death is recorded, the study goes on."""
    checkpoint = tmp_path / "c.jsonl"
    code = (
        "import gega, gega_problems as p; "
        "ga = gega.GEGA(p.box_genes(2, 0.0, 1.0), population_size=6, generations=6, seed=0); "
        f"gega.run(ga, p.dying, workers=1, checkpoint={str(checkpoint)!r}, verbose=0)"
    )
    done = subprocess.run([sys.executable, "-c", code], env=ENV, timeout=120, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    one = gega.load_result(checkpoint)
    two = gega.run(gega.GEGA(box_genes(2, 0.0, 1.0), population_size=6, generations=6, seed=0), dying, workers=2, verbose=0)
    assert one.evaluations[2]["errors"] == ["the worker process died"]
    assert (
        failures(one)
        == failures(two)
        == failures(gega.run(gega.GEGA(box_genes(2, 0.0, 1.0), population_size=6, generations=6, seed=0), refusing, verbose=0))
    )
    assert one.stop_reason == "generations"


def test_one_worker_is_the_same_study_as_in_this_process():
    """The worker process changes nothing: the same history as a fitness run in this process."""
    local = lambda genome, seed: noisy_run(genome, seed)  # noqa: E731 -- not picklable: runs in this process
    assert history(study(generations=12, run=local)) == history(study(generations=12))


# ---- Ctrl-C --------------------------------------------------------------------------------------


@needs_proc
@pytest.mark.parametrize("workers", ["1", "2", "inline"])
def test_ctrl_c_stops_at_once_leaves_no_process_and_resumes(tmp_path, workers):
    """SIGINT while runs hang: out within seconds, no worker left, nothing written after it; then resumed."""
    checkpoint = tmp_path / "c.jsonl"
    code = f"import gega_problems as p; p.interrupted_study({str(checkpoint)!r}, {workers!r})"
    process = subprocess.Popen(
        [sys.executable, "-c", code], env=ENV, stderr=subprocess.PIPE, text=True, preexec_fn=sigint_by_default
    )
    try:
        # the initial population's 12 runs and 6 fitness lines are in: the runs of the first child hang
        wait_for(lambda: checkpoint.exists() and len(checkpoint.read_bytes().splitlines()) >= 19, 120)
        time.sleep(1.0)
        before = checkpoint.read_bytes()
        workers_left = descendants(process.pid)
        assert workers == "inline" or workers_left
        interrupted = time.monotonic()
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=30)
        assert time.monotonic() - interrupted < 5.0
    finally:
        if process.poll() is None:
            for pid in descendants(process.pid) | {process.pid}:
                os.kill(pid, signal.SIGKILL)
            process.wait()
    assert process.returncode != 0 and "KeyboardInterrupt" in stderr
    wait_for(lambda: not alive(workers_left), 5)
    assert checkpoint.read_bytes() == before
    assert history(study(checkpoint, resume=True, generations=10)) == history(study(generations=10))
