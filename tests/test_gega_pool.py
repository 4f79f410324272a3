"""The driver's worker pool: a dead worker is replaced, and nothing is left running after a study."""

import multiprocessing
import os
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import numpy as np
import pytest
from gega_problems import box_genes, dying

import gega
from gega.pool import _WorkerPool


def children() -> set:
    return set(multiprocessing.active_children())


def test_dead_worker_is_replaced_and_shutdown_leaves_no_process():
    before = children()
    with _WorkerPool(2) as pool:
        assert pool.owned
        assert pool.submit(os.getenv, "OMP_NUM_THREADS").result() == "1"  # the workers' initializer ran
        first = children() - before
        assert first
        with pytest.raises(BrokenProcessPool):
            pool.submit(os._exit, 3).result()
        # a broken pool refuses new tasks: the refusal comes back as a failed future, not raised
        assert isinstance(pool.submit(os.getpid).exception(), BrokenProcessPool)
        manager = pool._executor._executor_manager_thread
        pool.replace()
        # nothing of the old pool goes on: its processes, and the thread that reaps them and records their end
        assert not manager.is_alive()
        assert not any(p.is_alive() for p in first)
        assert pool.submit(os.getpid).result() != os.getpid()
    assert children() <= before


def test_one_worker_runs_in_this_process():
    with _WorkerPool(1) as pool:
        assert not pool.owned
        assert pool.submit(os.getpid).result() == os.getpid()
        assert isinstance(pool.submit(int, "not a number").exception(), ValueError)


def test_an_executor_given_is_used_and_left_running():
    with ThreadPoolExecutor(1) as executor:
        with _WorkerPool(4, executor) as pool:
            assert not pool.owned
            assert pool.submit(sum, [1, 2]).result() == 3
        assert executor.submit(sum, [3, 4]).result() == 7


def test_dead_workers_in_a_batch_lose_no_other_run_and_leave_no_process():
    """Several children at once: a dying worker takes the runs of the others down, which run again."""
    before = children()
    ga = gega.GEGA(box_genes(2, 0.0, 1.0), population_size=6, generations=9, batch=3, seed=0)
    result = gega.run(ga, dying, workers=2, verbose=0)
    died = [e for e in result.evaluations if e["errors"]]
    assert died and all(e["genome"]["x0"] > 0.8 and e["errors"] == ["the worker process died"] for e in died)
    assert all(e["fitness"] < np.inf for e in result.evaluations if e["genome"]["x0"] <= 0.8)
    assert result.stop_reason == "generations" and len(result.evaluations) == 15
    assert children() <= before
