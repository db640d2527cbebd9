"""Minari datasets out and in, and TensorBoard events, against the files we write."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from imitate.cli.app import app
from imitate.registry.tasks import TASKS
from imitate.stages import imitation
from imitate.stages.demos import ARRAYS, load_dataset

REPO = Path(__file__).resolve().parents[2]
runner = CliRunner()


@pytest.fixture
def minari_home(tmp_path, monkeypatch):
    pytest.importorskip("minari")
    pytest.importorskip("h5py")
    home = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(home))
    return home


@pytest.mark.mujoco
@pytest.mark.slow
def test_hopper_dataset_round_trips_through_minari(tmp_path, minari_home):
    import minari

    # GIVEN the committed Hopper expert and dataset, with its final observations (replaying
    # them instead reproduces the dataset only on a CPU that gives its bytes: see below)
    src = tmp_path / "src"
    skip = shutil.ignore_patterns("checkpoint.pt")
    for part in ("data/hopper", "experts/hopper"):
        shutil.copytree(REPO / "results" / part, src / part, ignore=skip)
    result = runner.invoke(app, ["export-data", "hopper", "--minari", "--results", str(src)])
    assert result.exit_code == 0, result.output
    ds = minari.load_dataset("imitate/hopper/expert-v0")
    data = load_dataset(src / "data/hopper/demos.npz", TASKS["hopper"])
    assert ds.total_episodes == len(data.lengths) == 53 and ds.total_steps == data.lengths.sum()
    ep = next(iter(ds.iterate_episodes()))
    assert ep.observations.shape == (data.lengths[0] + 1, 11)  # the final observation too
    np.testing.assert_array_equal(ep.observations[:-1], data.obs[: data.lengths[0]])
    t1 = json.loads((src / "data/hopper/table1.json").read_text())
    score = minari.get_normalized_score(ds, np.array([t1["expert"]["mean"]]))
    assert score == pytest.approx(1.0)
    # WHEN imported again, THEN the arrays are identical
    dst = tmp_path / "dst"
    result = runner.invoke(app, ["import-data", "hopper", "--minari", "imitate/hopper/expert-v0",
                                 "--results", str(dst)])  # fmt: skip
    assert result.exit_code == 0, result.output
    back = load_dataset(dst / "data/hopper/demos.npz", TASKS["hopper"])
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(data, name), err_msg=name)
    np.testing.assert_array_equal(np.load(dst / "data/hopper/final_obs.npy"),
                                  np.load(src / "data/hopper/final_obs.npy"))  # fmt: skip
    meta = json.loads((dst / "data/hopper/meta.json").read_text())
    assert meta["source"]["minari"] == "imitate/hopper/expert-v0"


@pytest.mark.mujoco
def test_a_dataset_without_final_observations_gets_them_by_replaying_its_sampling(tmp_path):
    from imitate.stages.demos import sample_data
    from imitate.stages.minari_io import final_observations
    from imitate.store.runs import ImitateError, read_json, write_json

    # GIVEN a small Hopper dataset sampled here (a replay reproduces it only on the CPU that
    # sampled it), by the committed expert, its final_obs.npy then lost
    hopper = TASKS["hopper"]
    (tmp_path / "experts/hopper").mkdir(parents=True)
    shutil.copy(REPO / "results/experts/hopper/policy.pt", tmp_path / "experts/hopper")
    sample_data(hopper, tmp_path, trajectories=3, workers=2, order="start")
    path = tmp_path / "data/hopper/final_obs.npy"
    saved = np.load(path)
    path.unlink()
    # WHEN its final observations are asked for, THEN the replay gives them and saves them
    np.testing.assert_array_equal(final_observations(hopper, tmp_path), saved)
    np.testing.assert_array_equal(np.load(path), saved)
    # a replay that does not reproduce the stored arrays (another seed here) is refused
    path.unlink()
    meta = read_json(tmp_path / "data/hopper/meta.json")
    write_json(tmp_path / "data/hopper/meta.json", meta | {"seed": meta["seed"] + 1})
    with pytest.raises(ImitateError, match="did not reproduce it"):
        final_observations(hopper, tmp_path)
    assert not path.exists()


def _minari_cartpole(dataset_id, env_id="CartPole-v0", obs_dim=4):
    import gymnasium as gym
    import minari
    from minari.data_collector import EpisodeBuffer

    rng = np.random.default_rng(0)
    eps = []
    for i, n in enumerate((7, 12)):
        end = np.arange(n) == n - 1
        eps.append(EpisodeBuffer(id=i, observations=rng.standard_normal((n + 1, obs_dim)),
                                 actions=rng.integers(0, 2, n), rewards=np.ones(n),
                                 terminations=end, truncations=np.zeros(n, bool),
                                 infos={}))  # fmt: skip
    with pytest.warns(UserWarning):
        minari.create_dataset_from_buffers(dataset_id, eps, env=gym.make(env_id),
                                           data_format="hdf5")  # fmt: skip


def _import(dataset_id, results):
    return runner.invoke(app, ["import-data", "cartpole", "--minari", dataset_id, "--results",
                               str(results)])  # fmt: skip


def test_a_dataset_made_with_minaris_own_api_imports_and_trains(tmp_path, minari_home):
    _minari_cartpole("someone/cartpole/expert-v0")
    result = _import("someone/cartpole/expert-v0", tmp_path)
    assert result.exit_code == 0, result.output
    data = load_dataset(tmp_path / "data/cartpole/demos.npz", TASKS["cartpole"])
    assert data.lengths.tolist() == [7, 12] and data.terminated.all()
    record = imitation.run(TASKS["cartpole"], "bc", 2, 0, tmp_path, iterations=20)
    assert len(record["returns"]) == 50
    again = _import("someone/cartpole/expert-v0", tmp_path)
    assert again.exit_code == 1 and "--force replaces it" in again.output


def test_a_dataset_of_another_env_is_refused(tmp_path, minari_home):
    _minari_cartpole("someone/cartpole-v1/expert-v0", env_id="CartPole-v1")
    result = runner.invoke(
        app,
        [
            "import-data",
            "cartpole",
            "--minari",
            "someone/cartpole-v1/expert-v0",
            "--results",
            str(tmp_path),
        ],
    )
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert result.output.strip() == ("error: Minari dataset someone/cartpole-v1/expert-v0 is of "
                                     "CartPole-v1, not cartpole's CartPole-v0")  # fmt: skip
    missing = runner.invoke(app, ["import-data", "cartpole", "--minari", "nobody/x-v0"])
    assert missing.exit_code == 1 and "no local Minari dataset 'nobody/x-v0'" in missing.output


def test_tensorboard_events_equal_progress_csv(cartpole_results, tmp_path):
    pytest.importorskip("tensorboard")
    import csv

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    board = tmp_path / "tb"
    result = runner.invoke(
        app,
        [
            "run",
            "gail",
            "cartpole",
            "--trajectories",
            "1",
            "--iterations",
            "3",
            "--batch-size",
            "500",
            "--results",
            str(cartpole_results),
            "--tensorboard",
            str(board),
        ],
    )
    assert result.exit_code == 0, result.output
    run = board / "runs/cartpole/gail/trajs-1/seed-0"  # named like its results path
    acc = EventAccumulator(str(run))
    acc.Reload()
    out = imitation.run_dir(cartpole_results, "cartpole", "gail", 1, 0, 0.0)
    rows = list(csv.DictReader((out / "progress.csv").open()))
    for key in ("return_mean", "kl", "entropy", "disc_acc_expert", "env_steps"):
        events = acc.Scalars(key)
        assert [e.step for e in events] == [1, 2, 3]
        np.testing.assert_allclose([e.value for e in events], [float(r[key]) for r in rows],
                                   rtol=1e-6)  # float32 events  # fmt: skip
    assert [e.step for e in acc.Scalars("budget_eval_mean")] == [3]  # the last iteration


@pytest.mark.parametrize("garbage", [b"", b"hello", b"\x93NUMPY\x01\x00junk"])
def test_a_corrupt_final_obs_file_is_one_clear_error(tmp_path, garbage):
    from imitate.stages.demos import Dataset, save_dataset
    from imitate.stages.minari_io import final_observations
    from imitate.store.runs import ImitateError

    d = tmp_path / "data/cartpole"
    d.mkdir(parents=True)
    data = Dataset("cartpole", np.zeros((5, 4), np.float32), np.zeros(5, np.int64), np.ones(5),
                   np.array([5]), np.array([True]), np.array([False]))  # fmt: skip
    save_dataset(d / "demos.npz", data)
    (d / "final_obs.npy").write_bytes(garbage)
    with pytest.raises(ImitateError, match="corrupt file .*final_obs.npy"):
        final_observations(TASKS["cartpole"], tmp_path)
