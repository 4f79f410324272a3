"""Same seed, same result: whatever the executor; and a killed run resumes to the same result."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import distributed
import numpy as np
import pytest
from gega_problems import box_genes, noisy_fitness, slow_run, study

import gega

TESTS = Path(__file__).parent


def history(result):
    return [(e["index"], e["genome"], e["fitness"], e["seeds"], e["reused_from"]) for e in result.evaluations]


def test_same_seed_same_result_and_seeds_recorded():
    a, b, c = study(), study(), study(seed=12)
    assert history(a) == history(b) and history(a) != history(c)
    assert a.generations == b.generations
    assert all(len(e["seeds"]) == 2 for e in a.evaluations if e["reused_from"] is None)
    assert a.evaluations[3]["seeds"] == [gega.run_seed(11, 3, 0), gega.run_seed(11, 3, 1)]


@pytest.mark.parametrize("batch", [1, 3])
def test_one_worker_two_workers_identical(batch):
    one = study(batch=batch, generations=12)
    two = study(batch=batch, generations=12, workers=2)
    assert history(one) == history(two)
    assert one.best_genome == two.best_genome and one.population == two.population


def test_dask_local_cluster_identical():
    one = study(generations=10)
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    with cluster, distributed.Client(cluster) as client:
        client.run(sys.path.insert, 0, str(TESTS))  # the workers import the test problems
        dask = study(generations=10, executor=client.get_executor())
    assert history(one) == history(dask)


def test_checkpoint_loads_without_fitness(tmp_path):
    result = study(tmp_path / "run.jsonl", generations=15)
    loaded = gega.load_result(tmp_path / "run.jsonl")
    assert history(loaded) == history(result)
    assert loaded.generations == result.generations and loaded.best_fitness == result.best_fitness
    assert loaded.stop_reason == "generations"
    result.save(tmp_path / "result.json")
    assert json.loads((tmp_path / "result.json").read_text())["best_genome"] == result.best_genome


def test_checkpoint_of_other_settings_is_refused(tmp_path):
    study(tmp_path / "run.jsonl", generations=5)
    with pytest.raises(gega.CheckpointMismatchError, match="other settings"):
        study(tmp_path / "run.jsonl", resume=True, seed=99, generations=5)
    with pytest.raises(FileExistsError, match="resume=True"):
        study(tmp_path / "run.jsonl", generations=5)


def test_resume_after_a_write_cut_short(tmp_path):
    full = study(tmp_path / "full.jsonl", generations=20)
    lines = (tmp_path / "full.jsonl").read_bytes().splitlines(keepends=True)
    for cut in (len(lines) // 3, len(lines) // 2):
        partial = tmp_path / f"cut{cut}.jsonl"
        # the first `cut` lines, and half of the next one: a kill in the middle of a write
        partial.write_bytes(b"".join(lines[:cut]) + lines[cut][: len(lines[cut]) // 2])
        assert gega.load_result(partial).stop_reason == "incomplete"
        resumed = study(partial, resume=True, generations=20)
        assert history(resumed) == history(full)


def test_killed_study_resumes_to_the_same_result(tmp_path):
    """SIGKILL a running study at random moments, resume each time: same history, no run done twice."""
    reference = study(generations=40, run=slow_run)
    checkpoint = tmp_path / "killed.jsonl"
    rng = np.random.default_rng(0)
    command = [sys.executable, str(TESTS / "gega_problems.py"), str(checkpoint)]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    kills = 0
    for _ in range(4):
        process = subprocess.Popen(command, env=env)
        time.sleep(rng.uniform(0.8, 2.0))
        if process.poll() is None:
            process.send_signal(signal.SIGKILL)
            kills += 1
        process.wait()
    assert kills >= 2
    subprocess.run(command, env=env, check=True, timeout=300)
    resumed = gega.load_result(checkpoint)
    assert history(resumed) == history(reference)
    records = [json.loads(line) for line in checkpoint.read_text().splitlines()[1:]]
    runs = [(r["candidate"], r["repeat"]) for r in records if r["type"] == "run"]
    assert len(runs) == len(set(runs)) == 2 * resumed.n_evaluated


def test_repeats_are_separate_tasks(tmp_path):
    ga = gega.GEGA(box_genes(2, -1, 1), population_size=4, generations=3, seed=0)
    result = gega.run(ga, noisy_fitness(repeats=3), checkpoint=tmp_path / "r.jsonl", verbose=0)
    records = [json.loads(line) for line in (tmp_path / "r.jsonl").read_text().splitlines()[1:]]
    assert sum(r["type"] == "run" for r in records) == 3 * result.n_evaluated
    assert all(len(e["seeds"]) == 3 for e in result.evaluations if e["reused_from"] is None)
