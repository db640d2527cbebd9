"""Stage 2: the paper's subsampling, the dataset file, and every bad input."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from imitate.cli.app import app
from imitate.registry.tasks import TASKS
from imitate.stages.demos import (
    ARRAYS,
    Dataset,
    dataset_sha256,
    file_sha256,
    load_dataset,
    load_demos,
    sample_data,
    save_dataset,
    subsample,
    subsample_offsets,
)
from imitate.stages.expert import train_expert
from imitate.store.runs import ImitateError


def _hand_dataset(lengths, obs_dim=1, task="cartpole"):
    n = sum(lengths)
    k = len(lengths)
    return Dataset(
        task=task,
        obs=np.arange(n, dtype=np.float32).reshape(n, 1).repeat(obs_dim, 1),
        acts=np.arange(n) % 2,
        rewards=np.ones(n),
        lengths=np.array(lengths, np.int64),
        terminated=np.zeros(k, bool),
        truncated=np.ones(k, bool),
    )


def test_offsets_are_hos_randomstate_stream():
    # protocol §1.3: for f = 20 the first offsets are 12, 15, 0, 3, 3, 7, 9, 19, 18, 4, 6.
    np.testing.assert_array_equal(subsample_offsets(11, 20), [12, 15, 0, 3, 3, 7, 9, 19, 18, 4, 6])
    assert list(subsample_offsets(4, 20)) == [12, 15, 0, 3]  # same prefix for every k


def test_subsample_by_hand():
    # f = 5: offsets of RandomState(0).randint(0, 5, 3) are 4, 0, 3.
    assert list(subsample_offsets(3, 5)) == [4, 0, 3]
    data = _hand_dataset([12, 3, 9])  # pair ids 0..11 | 12..14 | 15..23
    demos = subsample(data, 3, 5)
    # traj 0: steps 4, 9 -> ids 4, 9; traj 1: step 0 -> id 12; traj 2: steps 3, 8 -> ids 18, 23
    np.testing.assert_array_equal(demos.obs[:, 0], [4, 9, 12, 18, 23])
    np.testing.assert_array_equal(demos.time, [4, 9, 0, 3, 8])
    np.testing.assert_array_equal(demos.acts, [0, 1, 0, 0, 1])


def test_trajectory_shorter_than_its_offset_gives_no_pairs():
    data = _hand_dataset([3, 10])  # offset 4 > length 3
    demos = subsample(data, 2, 5)
    np.testing.assert_array_equal(demos.obs[:, 0], [3, 8])  # only traj 1: steps 0, 5


def test_nested_sizes_are_prefixes_trajectory_by_trajectory():
    data = _hand_dataset([40, 37, 52, 33, 45])
    prev = None
    for k in range(1, 6):
        cur = subsample(data, k, 10).obs[:, 0]
        if prev is not None:
            np.testing.assert_array_equal(cur[: len(prev)], prev)
        prev = cur


def test_round_trip_is_bit_identical(tmp_path):
    data = _hand_dataset([5, 7], obs_dim=4)
    save_dataset(tmp_path / "d.npz", data)
    back = load_dataset(tmp_path / "d.npz", TASKS["cartpole"])
    for name in ("obs", "acts", "rewards", "lengths", "terminated", "truncated"):
        a, b = getattr(data, name), getattr(back, name)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name


def test_same_data_gives_the_same_file_bytes(tmp_path, monkeypatch):
    # Runs record the dataset file's hash: a regenerated dataset must not differ by timestamps.
    import time

    data = _hand_dataset([5, 7], obs_dim=4)
    save_dataset(tmp_path / "a.npz", data)
    monkeypatch.setattr(time, "time", lambda: 2e9)  # written "years later"
    monkeypatch.setattr(time, "localtime", lambda *a: (2033, 5, 18, 3, 33, 20, 2, 138, 0))
    save_dataset(tmp_path / "b.npz", data)
    assert file_sha256(tmp_path / "a.npz") == file_sha256(tmp_path / "b.npz")
    other = _hand_dataset([5, 6], obs_dim=4)
    save_dataset(tmp_path / "c.npz", other)
    assert file_sha256(tmp_path / "a.npz") != file_sha256(tmp_path / "c.npz")


def test_dataset_loads_with_numpy_alone(tmp_path):
    save_dataset(tmp_path / "d.npz", _hand_dataset([5, 7], obs_dim=4))
    z = np.load(tmp_path / "d.npz")
    assert str(z["task"]) == "cartpole" and z["obs"].shape == (12, 4)
    assert list(z["lengths"]) == [5, 7]


@pytest.fixture(scope="module")
def cartpole_results(tmp_path_factory):
    results = tmp_path_factory.mktemp("results")
    train_expert(TASKS["cartpole"], results, seed=0, iterations=15)
    sample_data(TASKS["cartpole"], results, trajectories=10, seed=0)
    return results


def test_sample_data_writes_dataset_meta_and_table1(cartpole_results):
    out = cartpole_results / "data/cartpole"
    meta = json.loads((out / "meta.json").read_text())
    assert meta["trajectories"] == 10 and meta["task"] == "cartpole"
    # The paper's pool: W = 7 rollouts at once, n + W - 1 stored in finishing order.
    assert meta["stored"] == 16
    assert meta["sampling"] == {"rule": "pool", "order": "finish", "workers": 7, "version": 2}
    assert len(meta["expert_sha256"]) == 64 and "git_revision" in meta
    assert meta["pairs_per_size"] == {"1": 20, "4": 80, "7": 140, "10": 200}  # the paper's
    t1 = json.loads((out / "table1.json").read_text())
    data = load_dataset(out / "demos.npz", TASKS["cartpole"])
    assert t1["expert"]["mean"] == pytest.approx(data.returns.mean())
    assert t1["expert"]["trajectories"] == len(data.lengths) == 16  # Table 1 over all stored
    assert t1["random"]["episodes"] == 50 and len(t1["random"]["returns"]) == 50
    assert 10 < t1["random"]["mean"] < 40  # the paper: 18.64 +/- 7.45


def test_a_missing_dataset_is_regenerated_bit_for_bit(cartpole_results, tmp_path, capsys):
    # Humanoid's dataset is too large to commit: run-all regenerates it from the expert.
    import shutil

    from imitate.sweep.run_all import ensure_dataset

    results = tmp_path / "r"
    shutil.copytree(cartpole_results, results)
    out = results / "data/cartpole"
    before = load_dataset(out / "demos.npz", TASKS["cartpole"])
    meta = json.loads((out / "meta.json").read_text())
    assert meta["demos_sha256"] == dataset_sha256(before)
    (out / "demos.npz").unlink()
    ensure_dataset("cartpole", results)
    after = load_dataset(out / "demos.npz", TASKS["cartpole"])
    assert file_sha256(out / "demos.npz") == file_sha256(
        cartpole_results / "data/cartpole/demos.npz"
    )
    assert all(np.array_equal(getattr(before, a), getattr(after, a)) for a in ARRAYS)
    regen = json.loads((out / "meta.json").read_text())
    assert regen["demos_sha256"] == meta["demos_sha256"] and "recorded_demos_sha256" not in regen
    assert capsys.readouterr().err == ""
    # Recorded from other data (another machine): kept beside the new hash, with a note.
    (out / "meta.json").write_text(json.dumps({**regen, "demos_sha256": "0" * 64}))
    (out / "demos.npz").unlink()
    ensure_dataset("cartpole", results)
    regen = json.loads((out / "meta.json").read_text())
    assert regen["recorded_demos_sha256"] == "0" * 64
    assert regen["demos_sha256"] == meta["demos_sha256"]
    assert "regenerated cartpole dataset differs" in capsys.readouterr().err
    # A corrupt meta.json is rewritten, not a dead end.
    (out / "meta.json").write_text("{not json")
    sample_data(TASKS["cartpole"], results, trajectories=10, seed=0)
    assert json.loads((out / "meta.json").read_text())["demos_sha256"] == meta["demos_sha256"]


def test_same_pairs_for_any_run_seed_and_repeated_loads(cartpole_results):
    # The loader takes no run seed: every algorithm and every run sees the same pairs.
    a = load_demos(cartpole_results, TASKS["cartpole"], 4)
    b = load_demos(cartpole_results, TASKS["cartpole"], 4)
    assert a.obs.tobytes() == b.obs.tobytes() and len(a.obs) == 80


def test_too_many_trajectories(cartpole_results):
    # 10 requested from a pool of W = 7: 16 stored, as the paper's (protocol §1.2)
    with pytest.raises(ImitateError, match="holds 16 trajectories; 17 requested"):
        load_demos(cartpole_results, TASKS["cartpole"], 17)


runner = CliRunner()


def _cli_fails(args, match):
    result = runner.invoke(app, args)
    assert result.exit_code == 1 and "Traceback" not in result.output, result.output
    lines = [x for x in result.output.splitlines() if x.strip()]
    assert len(lines) == 1 and match in lines[0], result.output


def test_missing_expert(tmp_path):
    _cli_fails(["sample-data", "cartpole", "--results", str(tmp_path)], "missing file")


def test_corrupt_expert(tmp_path):
    bad = tmp_path / "policy.pt"
    bad.write_bytes(b"\x00garbage")
    _cli_fails(
        ["sample-data", "cartpole", "--expert", str(bad), "--results", str(tmp_path)],
        "corrupt file",
    )


def test_show_without_dataset(tmp_path):
    _cli_fails(["sample-data", "acrobot", "--show", "--results", str(tmp_path)], "missing dataset")


def test_corrupt_dataset(tmp_path):
    path = tmp_path / "d.npz"
    path.write_bytes(b"PK\x03\x04 truncated zip")
    with pytest.raises(ImitateError, match="corrupt dataset"):
        load_dataset(path, TASKS["cartpole"])


def test_every_damaged_byte_is_a_clear_error_or_a_valid_load(tmp_path):
    # Damage inside a compressed member makes np.load raise zlib.error (and, in the header,
    # tokenize.TokenError), not only the zip errors: each must become one ImitateError.
    path = tmp_path / "d.npz"
    save_dataset(path, _hand_dataset([40, 30], obs_dim=4))
    good = path.read_bytes()
    for i in range(0, len(good), 3):
        path.write_bytes(good[:i] + bytes([good[i] ^ 0x5A]) + good[i + 1 :])
        try:
            load_dataset(path, TASKS["cartpole"])
        except ImitateError:
            pass
    for n in range(0, len(good), 37):  # truncated copies too
        path.write_bytes(good[:n])
        with pytest.raises(ImitateError, match="corrupt dataset"):
            load_dataset(path, TASKS["cartpole"])


def test_dataset_of_another_task(tmp_path):
    save_dataset(tmp_path / "d.npz", _hand_dataset([5], obs_dim=4, task="acrobot"))
    with pytest.raises(ImitateError, match="is for 'acrobot', not 'cartpole'"):
        load_dataset(tmp_path / "d.npz", TASKS["cartpole"])


def test_dataset_with_wrong_dimensions(tmp_path):
    save_dataset(tmp_path / "d.npz", _hand_dataset([5], obs_dim=3))
    with pytest.raises(ImitateError, match="wrong shapes"):
        load_dataset(tmp_path / "d.npz", TASKS["cartpole"])


def test_dataset_with_non_finite_values(tmp_path):
    data = _hand_dataset([5], obs_dim=4)
    data.obs[2, 1] = np.nan
    save_dataset(tmp_path / "d.npz", data)
    with pytest.raises(ImitateError, match="non-finite values in obs"):
        load_dataset(tmp_path / "d.npz", TASKS["cartpole"])


def test_cli_show_prints_pairs_beside_the_paper(cartpole_results):
    result = runner.invoke(app, ["sample-data", "cartpole", "--show", "--results",
                                 str(cartpole_results)])  # fmt: skip
    assert result.exit_code == 0
    assert "           4     80     80" in result.output
