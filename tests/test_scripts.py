"""scripts/halfcheetah_flips.py: the upside-down count of each rollout, with exact answers."""

import hashlib
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from imitate.registry.tasks import ALGO_VERSIONS
from imitate.sim.rollout import Batch

_PATH = Path(__file__).resolve().parents[1] / "scripts" / "halfcheetah_flips.py"
_spec = importlib.util.spec_from_file_location("halfcheetah_flips", _PATH)
flips = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(flips)


def _batch(pitches: list[list[float]], rewards: list[float]) -> Batch:
    """Rollouts of HalfCheetah's 17-d observation with the given pitch, one reward a step."""
    lengths = np.array([len(p) for p in pitches])
    n = int(lengths.sum())
    obs = np.zeros((n, 17), np.float32)
    obs[:, flips.PITCH] = np.concatenate(pitches)
    r = np.concatenate([np.full(len(p), x) for p, x in zip(pitches, rewards, strict=True)])
    return Batch(obs=obs, acts=np.zeros((n, 6)), rewards=r, time=np.zeros(n, np.int64),
                 lengths=lengths, terminated=np.zeros(len(lengths), bool),
                 final_obs=np.zeros((len(lengths), 17), np.float32))  # fmt: skip


def test_upside_down_counts_the_steps_past_a_quarter_turn_either_way_modulo_a_whole_turn():
    somersault = [0.0, 3.0, 2 * np.pi - 0.1, 2 * np.pi]
    b = _batch([[0.0, 1.5, -1.5, 0.2], [0.1, 1.6, 3.0, -2.0], [0.0, -1.58, 0.0, 0.0], somersault],
               [4, -1, 3, 4])  # fmt: skip
    frac, first = flips.upside_down(b)
    # pi/2 = 1.5708: 1.5 is not past it, 1.6, 3.0, -2.0 and -1.58 are; a whole turn is upright
    np.testing.assert_array_equal(frac, [0.0, 0.75, 0.25, 0.25])
    np.testing.assert_array_equal(first, [-1, 1, 1, 1])


def test_row_separates_the_rollouts_on_their_back_from_the_others():
    b = _batch([[0.0] * 4, [0.1, 1.6, 3.0, -2.0], [0.0, -1.58, 0.0, 0.0]], [4, -1, 3])
    r = flips.row(Path("runs/halfcheetah/gail/trajs-4/seed-0"), b)
    assert r["mean"] == "8.0" and r["median"] == "12.0"  # returns 16, -4, 12
    assert r["on its back > half the steps"] == "1 of 3" and r["their mean"] == "-4.0"
    assert r["they turn over at step"] == "1" and r["upside down briefly"] == 1
    assert r["the others' mean"] == "14.0"


def test_runs_are_ordered_by_algorithm_size_then_seed():
    runs = [Path(p) for p in ("gail/trajs-25/seed-0", "gail/trajs-4/seed-10", "gail/trajs-4/seed-2",
                              "fem/trajs-11/seed-0")]  # fmt: skip
    want = ["fem/trajs-11/seed-0", "gail/trajs-4/seed-2", "gail/trajs-4/seed-10",
            "gail/trajs-25/seed-0"]  # fmt: skip
    assert [r.as_posix() for r in sorted(runs, key=flips._order)] == want


def _run(results: Path, version: int, sha: str) -> Path:
    """A finished HalfCheetah GAIL run recording the given algorithm version and dataset hash."""
    run = results / "runs" / "halfcheetah" / "gail" / "trajs-4" / "seed-0"
    run.mkdir(parents=True, exist_ok=True)
    cfg = {"task": "halfcheetah", "algo": "gail", "algo_version": version,
           "dataset": {"sha256": sha}}  # fmt: skip
    (run / "config.json").write_text(json.dumps(cfg))
    (run / "eval.json").write_text(json.dumps({"mean": 1.0, "std": 0.0}))
    (run / "policy.pt").write_bytes(b"not a policy: a stale run is never loaded")
    return run


def test_a_stale_run_is_named_and_left_out_by_the_reports_rule(tmp_path, monkeypatch, capsys):
    demos = tmp_path / "data" / "halfcheetah" / "demos.npz"
    demos.parent.mkdir(parents=True)
    demos.write_bytes(b"demos")
    sha = hashlib.sha256(b"demos").hexdigest()
    current = ALGO_VERSIONS["gail"]
    run = _run(tmp_path, current, sha)
    assert flips.staleness(run, tmp_path) is None
    _run(tmp_path, current, "0" * 64)
    assert flips.staleness(run, tmp_path) == "dataset resampled"
    _run(tmp_path, current - 1, sha)
    assert flips.staleness(run, tmp_path) == "older algorithm"
    monkeypatch.setattr(sys, "argv", ["halfcheetah_flips.py", "--results", str(tmp_path)])
    flips.main()  # the stale run's policy.pt is not a policy: replaying it would raise
    out = capsys.readouterr().out
    assert "skipped " in out and "stale (older algorithm)" in out
    text = (tmp_path / "report" / "halfcheetah_flips.md").read_text()
    assert "No finished, current run." in text and "seed-0" not in text


def test_the_evaluating_cpu_is_the_last_trained_by_entrys_or_none_for_older_runs():
    xeon, epyc = {"cpu": "Intel Xeon"}, {"cpu": "AMD EPYC"}
    resumed = {"versions": epyc, "trained_by": [{"versions": xeon}, {"versions": epyc}]}
    assert flips.evaluated_on(resumed) == "AMD EPYC"
    assert flips.evaluated_on({"versions": xeon, "trained_by": [{"git_revision": "a"}]}) == (
        "Intel Xeon"
    )
    assert flips.evaluated_on({"versions": {}, "trained_by": [{"git_revision": "a"}]}) is None
    zen4 = epyc | {"cpu_id": "25/17 avx512f"}
    assert flips.evaluated_on({"trained_by": [{"versions": zen4}]}) == "AMD EPYC (25/17 avx512f)"


def test_a_run_named_by_its_model_alone_is_labelled_not_an_error_on_a_named_microarchitecture():
    # a run evaluated on an "AMD EPYC" of family 25/1 replays otherwise on one of
    # 25/17; before cpu_id both read "AMD EPYC", and the script stopped on the first such run
    old = flips.evaluated_on({"trained_by": [{"versions": {"cpu": "AMD EPYC"}}]})
    now = "AMD EPYC (25/17 avx512f)"
    ev, run = {"returns": [4307.2], "mean": 4307.2}, Path("runs/halfcheetah/gail/trajs-4/seed-3")
    assert flips.compare(run, np.array([4075.2]), ev, old, now) == (
        "evaluated on AMD EPYC; its eval.json mean 4307.2"
    )
    with pytest.raises(SystemExit, match="seed-3: the replayed returns differ"):
        flips.compare(run, np.array([4075.2]), ev, now, now)


def test_a_replay_must_be_exact_on_the_evaluating_cpu_and_is_labelled_on_another():
    ev = {"returns": [1.0, 2.5], "mean": 1.75}
    run = Path("runs/halfcheetah/gail/trajs-4/seed-0")
    assert flips.compare(run, np.array([1.0, 2.5]), ev, "AMD EPYC", "Intel Xeon") == "exact"
    with pytest.raises(SystemExit, match="seed-0: the replayed returns differ from its eval"):
        flips.compare(run, np.array([1.0, 2.6]), ev, "AMD EPYC", "AMD EPYC")
    note = flips.compare(run, np.array([1.0, 2.6]), ev, "Intel Xeon", "AMD EPYC")
    assert note == "evaluated on Intel Xeon; its eval.json mean 1.8"
    assert flips.compare(run, np.array([9.0, 2.6]), ev, None, "AMD EPYC") == (
        "evaluated on an unrecorded CPU; its eval.json mean 1.8"
    )
    b = _batch([[0.0] * 2], [1])
    assert flips.row(run, b, note)["replay"] == note and flips.row(run, b)["replay"] == "exact"
