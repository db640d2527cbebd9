"""scripts/bc_ablation.py: BC variants trained as the runs are, checked against the runs."""

import importlib.util
import json
import sys
from pathlib import Path

import pandas as pd
import pytest

from imitate.registry.tasks import get_task
from imitate.stages import imitation

_PATH = Path(__file__).resolve().parents[1] / "scripts" / "bc_ablation.py"
_spec = importlib.util.spec_from_file_location("bc_ablation", _PATH)
ablation = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ablation)

CARTPOLE = get_task("cartpole")


def test_cells_and_variants_parse_and_bad_ones_name_the_problem():
    assert ablation.parse_cells("mountaincar:10, cartpole:4") == [("mountaincar", 10),
                                                                  ("cartpole", 4)]  # fmt: skip
    assert ablation.parse_variant("steps=201") == ("steps", 201)
    assert ablation.parse_variant("raw-obs") == ("raw-obs", None)
    for bad, msg in [("cartpole", "not TASK:K"), ("cartpole:0", "not TASK:K"),
                     ("pong:4", "--cells: unknown task"), ("", "names no cell")]:  # fmt: skip
        with pytest.raises(SystemExit, match=msg):
            ablation.parse_cells(bad)
    for bad in ("steps=0", "steps=x", "dropout"):
        with pytest.raises(SystemExit, match="unknown variant"):
            ablation.parse_variant(bad)


def test_a_variant_of_the_runs_own_ingredients_repeats_the_run_exactly(cartpole_results):
    # ``imitate run bc --iterations 21`` and the variant steps=21 are the same BC, seed for seed
    for seed in (0, 1):
        rec = imitation.run(CARTPOLE, "bc", 1, seed, cartpole_results, iterations=21)
        r = ablation.bc_run(cartpole_results, "cartpole", 1, seed, "steps=21")
        assert r["mean_return"] == rec["mean"]
        assert r["kept_step"] in (0, 20)  # validation after steps 0 and 20, the last
        c = ablation.committed_run(cartpole_results, "cartpole", 1, seed)
        assert c["mean_return"] == rec["mean"] and c["kept_step"] == r["kept_step"]


def test_raw_observations_leave_the_standardiser_unfitted(cartpole_results, monkeypatch):
    seen = []
    real = imitation.train_and_evaluate_bc

    def spy(task, demos, seed, cfg, sampling, log, policy=None):
        out = real(task, demos, seed, cfg, sampling, log, policy)
        seen.append(out[0].obsnorm)
        return out

    monkeypatch.setattr(ablation, "train_and_evaluate_bc", spy)
    ablation.bc_run(cartpole_results, "cartpole", 1, 0, "steps=11")
    ablation.bc_run(cartpole_results, "cartpole", 1, 0, "raw-obs")
    fitted, raw = seen
    assert float(fitted.count) > 0 and float(raw.count) == 0  # the identity until an update


def _committed(root: Path, seed: int, mean: float, cpu: str | None) -> None:
    d = root / "runs" / "cartpole" / "bc" / "trajs-1" / f"seed-{seed}"
    d.mkdir(parents=True, exist_ok=True)
    (d / "eval.json").write_text(json.dumps({"mean": mean}))
    (d / "config.json").write_text(json.dumps({"versions": {"cpu_id": cpu}}))


def _runs(*means: float) -> pd.DataFrame:
    return pd.DataFrame({"task": "cartpole", "trajectories": 1, "seed": range(len(means)),
                         "mean_return": means})  # fmt: skip


def test_the_check_counts_repeats_and_stops_on_a_difference_on_the_runs_own_cpu(tmp_path):
    here = "cpu A"
    _committed(tmp_path, 0, 10.0, "other cpu")
    _committed(tmp_path, 1, 20.0, "other cpu")
    assert ablation.check(_runs(10.0, 21.0), tmp_path, here) == (
        "1 of 2 repeated exactly (committed on other cpu)"
    )
    _committed(tmp_path, 1, 20.0, here)
    assert ablation.check(_runs(10.0, 20.0), tmp_path, here) == (
        f"2 of 2 repeated exactly (committed on {here}, other cpu)"
    )
    _committed(tmp_path, 0, 10.0, here)
    assert ablation.check(_runs(10.0, 20.0), tmp_path, here) == (
        "2 of 2 repeated exactly (committed on this CPU)"
    )
    with pytest.raises(SystemExit, match="seed-1: trained again on its own CPU it scores 21.0"):
        ablation.check(_runs(10.0, 21.0), tmp_path, here)
    assert ablation.check(_runs(1.0), tmp_path / "none", here) == "no committed runs"


def test_the_table_sets_each_variant_beside_the_authors_runs(cartpole_results, monkeypatch):
    for seed in (0, 1):
        imitation.run(CARTPOLE, "bc", 1, seed, cartpole_results, iterations=21)
    out = cartpole_results / "ablation.md"
    argv = ["bc_ablation.py", "--experts", "ours", "--results", str(cartpole_results),
            "--cells", "cartpole:1", "--variants", "committed,steps=21", "--seeds", "2",
            "--out", str(out)]  # fmt: skip
    monkeypatch.setattr(sys, "argv", argv)
    ablation.main()
    text = out.read_text()
    assert "| cartpole | 1 | committed | 2 |" in text and "| cartpole | 1 | steps=21 | 2 |" in text
    assert "71.94 ± 23.94 [7]" in text  # the authors' 7 BC runs at k=1 (Table 3's cell)
    runs = pd.read_csv(out.with_suffix(".csv"))
    a = runs[runs.variant == "committed"].mean_return.to_numpy()
    b = runs[runs.variant == "steps=21"].mean_return.to_numpy()
    assert (a == b).all() and len(a) == 2


def test_a_source_without_the_tasks_data_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["bc_ablation.py", "--results", str(tmp_path),
                                      "--cells", "cartpole:1"])  # fmt: skip
    with pytest.raises(SystemExit, match="no cartpole dataset there"):
        ablation.main()


def test_an_interrupted_ablation_resumes_from_its_csv_and_retrains_runs_of_other_data(
    cartpole_results, monkeypatch
):
    from imitate.store.runs import dataset_digest

    csv = cartpole_results / "ablation.csv"
    digest = dataset_digest(cartpole_results, "cartpole")
    pd.DataFrame([
        {"task": "cartpole", "trajectories": 1, "algo": "bc", "causal_entropy": 0.0,
         "variant": "steps=21", "seed": 0, "mean_return": 123.0, "kept_step": 20,
         "data_sha256": digest},
        {"task": "cartpole", "trajectories": 1, "algo": "bc", "causal_entropy": 0.0,
         "variant": "steps=21", "seed": 1, "mean_return": 456.0, "kept_step": 20,
         "data_sha256": "another dataset"},
        {"task": "acrobot", "trajectories": 4, "algo": "bc", "causal_entropy": 0.0,
         "variant": "raw-obs", "seed": 0, "mean_return": -90.0, "kept_step": 100,
         "data_sha256": "x"},
    ]).to_csv(csv, index=False)  # fmt: skip
    trained = []
    real = ablation.bc_run
    monkeypatch.setattr(ablation, "bc_run", lambda *a: trained.append(a) or real(*a))
    runs = ablation.collect(cartpole_results, [("cartpole", 1)], ["steps=21"], 2, csv)
    assert [a[3] for a in trained] == [1]  # seed 0 reused; seed 1 ran on another dataset
    assert runs.mean_return.iloc[0] == 123.0 and runs.mean_return.iloc[1] != 456.0
    kept = pd.read_csv(csv)
    assert len(kept) == 3 and (kept.task == "acrobot").any()  # another cell's row stays


def test_a_cells_dataset_is_read_once_and_again_when_its_file_changes(
    cartpole_results, monkeypatch
):
    import os

    from imitate.stages.demos import dataset_file

    reads = []
    real = ablation.load_demos
    monkeypatch.setattr(ablation, "load_demos", lambda *a: reads.append(a) or real(*a))
    ablation._read_demos.cache_clear()
    first = ablation.cell_demos(cartpole_results, "cartpole", 1)
    assert ablation.cell_demos(cartpole_results, "cartpole", 1) is first and len(reads) == 1
    path = dataset_file(cartpole_results, "cartpole")
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    try:
        again = ablation.cell_demos(cartpole_results, "cartpole", 1)
    finally:
        os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert again is not first and len(reads) == 2
    assert (again.obs == first.obs).all()


REPO = Path(__file__).resolve().parents[1]


def test_the_authors_observation_variant_trains_on_acrobot_v0s_angles(tmp_path, monkeypatch):
    import shutil

    src = REPO / "results/authors/data/acrobot/demos.npz"
    if not src.exists():
        pytest.skip("no committed authors' Acrobot dataset")
    (tmp_path / "data/acrobot").mkdir(parents=True)
    shutil.copy(src, tmp_path / "data/acrobot/demos.npz")
    seen = []
    real = imitation.train_and_evaluate_bc

    def spy(task, demos, seed, cfg, sampling, log, policy=None):
        seen.append((policy, demos))
        return real(task, demos, seed, ablation.BCConfig(steps=11, eval_every=10), sampling, log,
                    policy)  # fmt: skip

    monkeypatch.setattr(ablation, "train_and_evaluate_bc", spy)
    ablation.bc_run(tmp_path, "acrobot", 1, 0, "authors-obs")
    ablation.bc_run(tmp_path, "acrobot", 1, 0, "authors-raw-obs")
    (fitted, demos), (raw, _) = seen
    assert fitted.obs_map.name == "acrobot-v0" and fitted.net[0].in_features == 4
    angles = fitted.obs_map.numpy(demos.obs).astype("float64")
    assert fitted.obsnorm.mean.numpy() == pytest.approx(angles.mean(0), rel=1e-9)
    assert float(raw.obsnorm.count) == 0 and raw.obs_map.name == "acrobot-v0"
    # a task whose observation is the authors' already: refused before anything runs
    monkeypatch.setattr(sys, "argv", ["bc_ablation.py", "--results", str(tmp_path), "--experts",
                                      "ours", "--cells", "cartpole:1",
                                      "--variants", "authors-obs"])  # fmt: skip
    with pytest.raises(SystemExit, match="cartpole's observation is already the authors'"):
        ablation.main()
