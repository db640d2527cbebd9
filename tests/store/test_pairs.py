"""The committed pairs of a dataset too large to commit: the same arrays, hash and runs."""

import json
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from imitate.cli.app import app
from imitate.registry.tasks import TASKS
from imitate.stages.demos import (
    Dataset,
    file_sha256,
    load_dataset,
    load_demos,
    pairs_per_size,
    sample_data,
    save_dataset,
    subsample,
    write_pairs,
)
from imitate.stages.expert import train_expert
from imitate.store.pairs import PAIRS_FILE, Pairs, load_pairs, save_pairs, source_sha256
from imitate.store.runs import ImitateError, dataset_digest

CARTPOLE = TASKS["cartpole"]  # f = 10, sizes 1, 4, 7, 10
runner = CliRunner()


def _dataset(lengths, seed=0):
    rng = np.random.default_rng(seed)
    n, k = sum(lengths), len(lengths)
    return Dataset("cartpole", rng.standard_normal((n, 4)).astype(np.float32),
                   rng.integers(0, 2, n), rng.standard_normal(n), np.array(lengths, np.int64),
                   np.ones(k, bool), np.zeros(k, bool))  # fmt: skip


@pytest.fixture
def big(monkeypatch):
    """Every dataset counts as too large to commit."""
    monkeypatch.setattr("imitate.stages.demos.COMMIT_LIMIT", 0)


def _write(tmp_path, data):
    out = tmp_path / "data/cartpole"
    out.mkdir(parents=True)
    save_dataset(out / "demos.npz", data)
    write_pairs(out, CARTPOLE, data)
    return out


def test_pairs_hold_every_size_exactly(tmp_path, big):
    # Lengths 3 and 5 lie below some offsets (RandomState(0) gives 5, 0, 3, 3, 7, 9, ...).
    data = _dataset([3, 57, 200, 5, 41, 12, 200, 99, 8, 130, 77, 64])
    out = _write(tmp_path, data)
    pairs = load_pairs(out / PAIRS_FILE, CARTPOLE)
    assert pairs.source_sha256 == file_sha256(out / "demos.npz")
    assert np.array_equal(pairs.lengths, data.lengths)
    assert np.array_equal(pairs.returns, data.returns) and len(pairs.counts) == 10
    from_demos = {k: load_demos(tmp_path, CARTPOLE, k) for k in CARTPOLE.dataset_sizes}
    (out / "demos.npz").unlink()
    for k, want in from_demos.items():
        got = load_demos(tmp_path, CARTPOLE, k)
        assert got.trajectories == k
        for a in ("obs", "acts", "time"):
            x, y = getattr(got, a), getattr(want, a)
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), (k, a)
    assert pairs_per_size(tmp_path, CARTPOLE) == {k: len(d.obs) for k, d in from_demos.items()}


def test_the_digest_is_the_demos_hash_whichever_file_is_there(tmp_path, big):
    out = _write(tmp_path, _dataset([50] * 12))
    want = file_sha256(out / "demos.npz")
    assert dataset_digest(tmp_path, "cartpole") == want
    (out / "demos.npz").unlink()
    assert dataset_digest(tmp_path, "cartpole") == want == source_sha256(out / PAIRS_FILE)
    (out / PAIRS_FILE).write_bytes(b"PK\x03\x04 damaged")
    assert dataset_digest(tmp_path, "cartpole") is None
    assert dataset_digest(tmp_path, "acrobot") is None


def test_small_datasets_keep_no_pairs_and_a_new_dataset_renews_them(tmp_path, monkeypatch):
    out = tmp_path / "data/cartpole"
    out.mkdir(parents=True)
    first, second = _dataset([50] * 12, seed=1), _dataset([60] * 12, seed=2)
    save_dataset(out / "demos.npz", first)
    with monkeypatch.context() as m:
        m.setattr("imitate.stages.demos.COMMIT_LIMIT", 0)
        write_pairs(out, CARTPOLE, first)
        save_dataset(out / "demos.npz", second)  # resampled: the pairs follow the new file
        write_pairs(out, CARTPOLE, second)
        assert source_sha256(out / PAIRS_FILE) == file_sha256(out / "demos.npz")
        assert len(load_pairs(out / PAIRS_FILE, CARTPOLE).obs) == len(subsample(second, 10, 10).obs)
    write_pairs(out, CARTPOLE, second)  # under the limit: committed whole, no pairs file
    assert not (out / PAIRS_FILE).exists()


def _pairs(**change):
    fields = dict(task="cartpole", obs=np.zeros((6, 4), np.float32), acts=np.zeros(6, np.int64),
                  time=np.arange(6), counts=np.array([2, 4]), lengths=np.array([20, 40]),
                  returns=np.array([1.0, 2.0]), every=10, source_sha256="ab" * 32)  # fmt: skip
    return Pairs(**{**fields, **change})


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"task": "acrobot"}, "is for 'acrobot', not 'cartpole'"),
        ({"every": 5}, "was cut every 5 steps; cartpole subsamples every 10"),
        ({"obs": np.zeros((6, 3), np.float32)}, "wrong shapes"),
        ({"counts": np.array([2, 5])}, "wrong shapes"),
        ({"counts": np.array([2, 2, 2])}, "wrong shapes"),
        ({"returns": np.array([1.0, np.inf])}, "non-finite values in returns"),
        ({"obs": np.full((6, 4), np.nan, np.float32)}, "non-finite values in obs"),
    ],
)
def test_bad_pairs_files_are_named(tmp_path, change, message):
    save_pairs(tmp_path / PAIRS_FILE, _pairs(**change))
    with pytest.raises(ImitateError, match=message):
        load_pairs(tmp_path / PAIRS_FILE, CARTPOLE)


def test_damaged_pairs_files_and_sizes_beyond_them(tmp_path):
    path = tmp_path / PAIRS_FILE
    save_pairs(path, _pairs())
    good = path.read_bytes()
    assert load_pairs(path, CARTPOLE).first(1)[0].shape == (2, 4)
    with pytest.raises(ImitateError, match="holds the pairs of 2 trajectories; 3 requested"):
        load_pairs(path, CARTPOLE).first(3)
    for n in range(0, len(good), 41):
        path.write_bytes(good[:n])
        with pytest.raises(ImitateError, match="corrupt pairs file"):
            load_pairs(path, CARTPOLE)


@pytest.fixture(scope="module")
def pairs_only(tmp_path_factory):
    """A CartPole results tree as a fresh checkout has Humanoid's: pairs.npz, no demos.npz."""
    results = tmp_path_factory.mktemp("results")
    train_expert(CARTPOLE, results, seed=0, iterations=15)
    with pytest.MonkeyPatch.context() as m:
        m.setattr("imitate.stages.demos.COMMIT_LIMIT", 0)
        sample_data(CARTPOLE, results, trajectories=10, seed=0)
    full = tmp_path_factory.mktemp("full")
    shutil.copytree(results, full, dirs_exist_ok=True)
    (results / "data/cartpole/demos.npz").unlink()
    return results, full


def test_runs_on_the_pairs_alone_match_runs_on_the_dataset(pairs_only):
    from imitate.sweep.run_all import dataset_staleness

    results, full = pairs_only
    assert dataset_staleness("cartpole", results) is None  # nothing to resample
    meta = (results / "data/cartpole/meta.json").read_text()
    sample_data(CARTPOLE, results, trajectories=10, seed=0)  # reused, not resampled
    assert (results / "data/cartpole/meta.json").read_text() == meta
    assert not (results / "data/cartpole/demos.npz").exists()
    args = ["run", "bc", "cartpole", "--trajectories", "4", "--iterations", "30"]
    records = []
    for tree in (full, results):
        result = runner.invoke(app, [*args, "--results", str(tree)])
        assert result.exit_code == 0, result.output
        run = tree / "runs/cartpole/bc/trajs-4/seed-0"
        records.append((json.loads((run / "config.json").read_text()),
                        json.loads((run / "eval.json").read_text())))  # fmt: skip
    (cfg_full, ev_full), (cfg_pairs, ev_pairs) = records
    assert cfg_pairs["dataset"]["sha256"] == cfg_full["dataset"]["sha256"]
    assert cfg_pairs["dataset"]["sha256"] == file_sha256(full / "data/cartpole/demos.npz")
    assert cfg_pairs["dataset"]["pairs"] == cfg_full["dataset"]["pairs"] == 80
    assert ev_pairs["returns"] == ev_full["returns"]


def test_pairs_only_show_and_what_needs_the_whole_file(pairs_only):
    results, _ = pairs_only
    result = runner.invoke(app, ["sample-data", "cartpole", "--show", "--results", str(results)])
    assert result.exit_code == 0 and "           4     80     80" in result.output
    with pytest.raises(ImitateError, match=r"only its training pairs, pairs\.npz, are here"):
        load_dataset(results / "data/cartpole/demos.npz", CARTPOLE)


def test_an_executor_without_shared_disk_ships_the_pairs(pairs_only):
    from imitate.sweep.executors import _job_inputs, run_packed
    from imitate.sweep.jobs import Job

    results, full = pairs_only
    job = Job("run", "cartpole", "bc", 7, 0, 0.0, 20)
    inputs = _job_inputs(job, results)
    assert set(inputs) == {"data/cartpole/pairs.npz"}
    _, files = run_packed(job, inputs, force=False)
    args = ["run", "bc", "cartpole", "--trajectories", "7", "--iterations", "20"]
    assert runner.invoke(app, [*args, "--results", str(full)]).exit_code == 0
    want = json.loads((job.out_dir(full) / "eval.json").read_text())
    got = json.loads(files[str(job.out_dir(results).relative_to(results) / "eval.json")])
    assert got["returns"] == want["returns"]
