"""Shared-bound pruning: the runs of a candidate bound it together, and the study still decides as the unpruned one."""

import json
import warnings

import pytest
from gega_problems import CURVE_REPEATS, curve_returns, sharing_curve_study
from test_gega_pruning import check_against_unpruned, episodes_run, records, without_wall_time

import gega
from sb3_tocla.tuning import SB3Fitness


@pytest.mark.parametrize("workers", [1, 2])
def test_shared_bounds_prune_more_and_change_no_decision(tmp_path, workers):
    full = sharing_curve_study(prune=False, checkpoint=tmp_path / "full.jsonl")
    own = sharing_curve_study(share_bounds=False, workers=workers, checkpoint=tmp_path / "own.jsonl")
    shared = sharing_curve_study(workers=workers, checkpoint=tmp_path / "shared.jsonl")
    check_against_unpruned(own, full)
    check_against_unpruned(shared, full)
    # more genomes pruned, fewer episodes run: by a margin on this problem, one worker or two
    assert shared.n_pruned > own.n_pruned
    assert episodes_run(tmp_path / "shared.jsonl") < 0.9 * episodes_run(tmp_path / "own.jsonl")
    # the runs of a genome that stopped together: the one that stopped could not have on its own
    helped = [
        e
        for e in shared.evaluations
        if e["pruned"] and all(-sum(r) / CURVE_REPEATS < e["stop_at"] for r in e["results"] if len(r) < 30)
    ]
    assert helped
    # the temporary folder of the partial results is gone
    assert not list(tmp_path.glob("gega-bounds-*"))


def test_one_worker_shares_the_finished_run_and_is_reproducible(tmp_path):
    # with one worker the runs of a genome go one after the other: the second sees the whole first
    first = sharing_curve_study(checkpoint=tmp_path / "a.jsonl", bounds_folder=tmp_path / "bounds")
    second = sharing_curve_study(checkpoint=tmp_path / "b.jsonl")
    assert without_wall_time(first) == without_wall_time(second)
    assert list((tmp_path / "bounds").iterdir()) == []  # its own folder in the one given, removed at the end
    checked = 0
    for e in first.evaluations:
        if e["pruned"]:
            run0, run1 = e["results"]
            genome = e["genome"]
            assert run0 == curve_returns(genome, e["seeds"][0])[: len(run0)]
            if len(run0) == 30:  # the first ran to its end: the second stopped as soon as both proved the bound
                # (a run checks after each episode: at the earliest after its first)
                assert -(sum(run0) + sum(run1)) / CURVE_REPEATS >= e["stop_at"]
                assert len(run1) == 1 or e["stop_at"] > -(sum(run0) + sum(run1[:-1])) / CURVE_REPEATS
                checked += 1
    assert checked >= 3


def test_resume_between_the_runs_of_a_pruned_genome(tmp_path):
    full = sharing_curve_study(checkpoint=tmp_path / "full.jsonl")
    lines = (tmp_path / "full.jsonl").read_bytes().splitlines(keepends=True)
    kinds = records(tmp_path / "full.jsonl")
    # just after the first run of a pruned genome whose second run stopped with its help
    pruned = [r["candidate"] for r in kinds if r["type"] == "fitness" and r["pruned"]]
    cuts = [
        i + 2
        for i, r in enumerate(kinds)
        if r["type"] == "run" and r["repeat"] == 0 and r["candidate"] in pruned[len(pruned) // 2 :]
    ][:2]
    assert cuts
    for cut in cuts:
        partial = tmp_path / f"cut{cut}.jsonl"
        partial.write_bytes(b"".join(lines[:cut]))
        resumed = sharing_curve_study(checkpoint=partial, resume=True)
        # the second run was given the first one's recorded result: it stopped where it did uninterrupted
        assert without_wall_time(resumed) == without_wall_time(full)
    # and resumed with each run on its own: the same decisions
    partial.write_bytes(b"".join(lines[: cuts[0]]))
    check_against_unpruned(
        sharing_curve_study(checkpoint=partial, resume=True, share_bounds=False), sharing_curve_study(prune=False)
    )


def test_peers_out_of_reach_bound_on_their_own(tmp_path):
    peers = gega.Peers(tmp_path / "missing", "c0-x", 0, 2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        peers.publish([1.0])
        peers.publish([1.0, 2.0])
    assert len(caught) <= 1 and peers.others() == []
    # in reach: each sees the others' latest, not its own
    one, two, three = (gega.Peers(tmp_path, "c3-y", r, 3) for r in range(3))
    one.publish({"returns": [1.0]})
    two.publish({"returns": [2.0]})
    two.publish({"returns": [2.0, 3.0]})
    assert three.others() == [{"returns": [1.0]}, {"returns": [2.0, 3.0]}]
    assert one.others() == [{"returns": [2.0, 3.0]}]
    assert json.loads((tmp_path / "c3-y.1.json").read_text()) == {"returns": [2.0, 3.0]}
    assert not list(tmp_path.glob("*.tmp"))


def test_peers_whose_folder_went_after_they_published_stay_silent(tmp_path, monkeypatch):
    # a run still going after its study stopped and removed the folder: nothing to warn about
    monkeypatch.setattr(gega.peers, "_warned", False)
    folder = tmp_path / "shared"
    folder.mkdir()
    peers = gega.Peers(folder, "c1-z", 0, 2)
    peers.publish([1.0])
    (folder / "c1-z.0.json").unlink()
    folder.rmdir()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        peers.publish([1.0, 2.0])
    assert caught == [] and peers.others() == []
    # one that never reached its folder still warns
    with pytest.warns(RuntimeWarning, match="cannot share their bounds"):
        gega.Peers(folder, "c2-z", 0, 2).publish([1.0])


def test_shares_bounds_needs_prunable():
    with pytest.raises(ValueError, match="shares_bounds=True needs prunable=True"):
        gega.FitnessByApproximation(lambda g, s: 0.0, sum, repeats=2, shares_bounds=True)


class FakePeers:
    def __init__(self, theirs):
        self.theirs = theirs
        self.published = []

    def publish(self, partial):
        self.published.append(partial)

    def others(self):
        return [dict(returns=r) for r in self.theirs]


def test_sb3_fitness_counts_its_peers_episodes():
    fitness = SB3Fitness("TOCLA", "MountainCarContinuous-v0", episodes=10, repeats=2, best=100.0)
    mine = [-20.0, -20.0]  # (1/2) (120 + 120) = 120 on its own
    alone = fitness.lower_bound([mine])
    together = fitness.lower_bound([mine, [-30.0, -30.0, -30.0]])
    stop_at = (alone + together) / 2
    assert not fitness._settled(stop_at, None, mine)
    peers = FakePeers([[-30.0, -30.0, -30.0]])
    assert fitness._settled(stop_at, peers, mine)
    assert peers.published == [dict(returns=mine)]
    # a peer that returned more than B proves nothing (it raises PruningError itself)
    assert not fitness._settled(stop_at, FakePeers([[-30.0, 150.0, -30.0, -30.0, -30.0]]), mine)
    assert fitness.as_fitness().shares_bounds


def test_trajectory_of_shared_bound_study_with_batches(tmp_path):
    # a batch of children in flight at once, two workers: their runs interleave, the decisions do not move
    settings = dict(generations=24, batch=3)
    full = sharing_curve_study(prune=False, **settings)
    shared = sharing_curve_study(workers=2, **settings)
    check_against_unpruned(shared, full)
    assert shared.n_pruned >= 3
