"""imitate report: the paper's numbers as data, Table 3 cells by hand, robustness, no torch."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from imitate.registry.tasks import ALGOS
from imitate.report import figures, tables
from imitate.report import writer as report
from imitate.store.runs import file_sha256


def test_paper_csv_spot_checks_against_the_appendix():
    p = report.paper_results()
    cell = lambda **kw: p[np.logical_and.reduce([p[k] == v for k, v in kw.items()])]  # noqa: E731
    assert cell(task="acrobot", algo="bc", trajectories=1)[["mean", "std"]].values.tolist() == [
        [-130.60, 36.10]]  # fmt: skip
    assert cell(task="hopper", algo="gail", trajectories=25)["mean"].item() == 3615.54
    assert cell(task="reacher", algo="gail", trajectories=4, causal_entropy=0.001)[
        "mean"].item() == -32.37  # fmt: skip
    hum = cell(task="humanoid", algo="gail", trajectories=240)
    assert hum["mean"].item() == 10361.94 and np.isnan(hum["std"].item())  # one run: no std
    assert cell(task="walker", algo="expert")[["mean", "std"]].values.tolist() == [
        [6717.08, 845.62]
    ]
    assert cell(task="mountaincar", algo="random")["mean"].item() == -200.0


def test_every_paper_grid_cell_has_a_paper_row():
    from imitate.sweep import run_all as sweep

    p = report.paper_results()
    keys = {(r.task, r.algo, int(r.trajectories), float(r.causal_entropy))
            for r in p[p.source == "Table 3"].itertuples()}  # fmt: skip
    grid = sweep.grid(sweep.resolve_tasks("all"), list(ALGOS), "paper")
    cells = {(j.task, j.algo, j.trajectories, j.causal_entropy) for j in grid}
    assert cells == keys and len(cells) == 136


def _run(results: Path, task, algo, k, seed, returns, lam=0.0, iterations=301, batch=5000,
         version=2):  # fmt: skip
    d = (
        results
        / "runs"
        / task
        / (algo + (f"-ent{lam:g}" if lam else ""))
        / f"trajs-{k}"
        / f"seed-{seed}"
    )
    d.mkdir(parents=True)
    cfg = {"task": task, "algo": algo, "trajectories": k, "seed": seed, "causal_entropy": lam,
           "algo_version": version}  # fmt: skip
    cfg |= {"bc": {"steps": iterations}} if algo == "bc" else {
        "trpo": {"iterations": iterations, "batch_size": batch}}  # fmt: skip
    (d / "config.json").write_text(json.dumps(cfg))
    (d / "eval.json").write_text(json.dumps({"returns": returns}))
    return d


def test_table3_cells_by_hand(tmp_path):
    # protocol §7: Acrobot BC, 1 trajectory, per-run means -> -130.60 +/- 36.10.
    means = [-91.26, -148.49, -200.00, -84.43, -142.08, -117.26, -130.68]
    for s, m in enumerate(means):
        _run(tmp_path, "acrobot", "bc", 1, s, [m - 1.0, m + 1.0], iterations=1001)
    _run(tmp_path, "cartpole", "gail", 4, 0, [180.0, 190.0, 200.0])  # a cell with one run
    _run(tmp_path, "cartpole", "fem", 4, 0, [150.0], iterations=30)  # a smaller budget
    t3 = report.table3(report.collect(tmp_path).runs)
    t3 = t3[t3.causal_entropy == 0].set_index(["task", "algo", "trajectories"])  # unique keys
    acro = t3.loc[("acrobot", "bc", 1)]
    assert acro["runs"] == 7 and acro["flags"] == ""
    # band: max(2 x 36.10, 5% of the paper's expert - random = 0.05 x 124.75)
    assert acro["band"] == pytest.approx(72.2) and acro["within_band"]
    # per-run means are the 2-decimal values of docs/protocol.md, so the std agrees to 0.01
    assert round(acro["mean"], 2) == -130.60 and acro["std"] == pytest.approx(36.10, abs=0.01)
    one = t3.loc[("cartpole", "gail", 4)]
    # one run: the ± is its std over its rollouts (population), as the paper's one-policy cells
    assert (one["runs"], one["mean"], one["std_over"]) == (1, 190.0, "3 rollouts")
    assert one["std"] == pytest.approx(np.std([180.0, 190.0, 200.0]))
    assert one["flags"] == "1/7 runs" and one["paper_mean"] == 200.0
    assert "smaller budget" in t3.loc[("cartpole", "fem", 4)]["flags"]
    missing = t3.loc[("mountaincar", "gail", 10)]
    assert missing["runs"] == 0 and np.isnan(missing["mean"]) and missing["flags"] == "not run"


def test_malformed_and_partial_runs_are_reported_and_skipped(tmp_path):
    _run(tmp_path, "cartpole", "gail", 1, 0, [200.0])
    bad = _run(tmp_path, "cartpole", "gail", 1, 1, [200.0])
    (bad / "eval.json").write_text('{"returns": [200.0, ')  # truncated
    worse = _run(tmp_path, "cartpole", "gail", 1, 2, [200.0])
    (worse / "eval.json").write_text('{"returns": "many"}')
    nan = _run(tmp_path, "cartpole", "gail", 1, 3, [200.0])
    (nan / "eval.json").write_text('{"returns": [NaN]}')
    partial = _run(tmp_path, "cartpole", "gail", 1, 4, [200.0])
    (partial / "eval.json").unlink()  # still running: not a problem, just not counted
    got = report.collect(tmp_path)
    assert len(got.runs) == 1 and len(got.problems) == 3
    assert all("skipped" in p for p in got.problems)


def test_write_report_tables_figures_readme(tmp_path):
    for s in range(2):
        d = _run(tmp_path, "cartpole", "gail", 1, s, [150.0 + 10 * s])
        (d / "progress.csv").write_text("iter,return_mean\n0,20.0\n1,150.0\n")
        _run(tmp_path, "cartpole", "bc", 1, s, [60.0 + s], iterations=1001)
    for lam in (0.0, 0.001):
        _run(tmp_path, "reacher", "gail", 4, 0, [-10.0 - 1000 * lam], lam=lam, iterations=201,
             batch=50000)  # fmt: skip
    # A Hopper GAIL run of 10 iterations with budget evaluations after 2, 5 and 10
    d = _run(tmp_path, "hopper", "gail", 4, 0, [3000.0], iterations=10, batch=50000)
    rows = ["iter,env_steps,return_mean,budget_eval_mean,budget_eval_std"]
    for i in range(10):
        ev = {1: 14.47 + 0.25 * 3557.0, 4: 14.47 + 0.5 * 3557.0, 9: 14.47 + 3557.0}.get(i)
        rows.append(f"{i},{(i + 1) * 50000},1.0,{'nan' if ev is None else ev},0.0")
    (d / "progress.csv").write_text("\n".join(rows) + "\n")
    tasks = {"cartpole": (200.0, 20.0), "reacher": (-4.0, -43.0), "hopper": (3500.0, 14.47)}
    for task, (expert, rand) in tasks.items():
        data = tmp_path / "data" / task
        data.mkdir(parents=True)
        (data / "table1.json").write_text(
            json.dumps(
                {"expert": {"mean": expert, "std": 0.0}, "random": {"mean": rand, "std": 8.0}}
            )
        )
    # A Hopper GAIL run in flight: a checkpoint, 3 of its 10 iterations, no eval.json yet
    flight = _run(tmp_path, "hopper", "gail", 25, 0, [0.0], iterations=10, batch=50000)
    (flight / "eval.json").unlink()
    (flight / "checkpoint.pt").write_bytes(b"ckpt")
    (flight / "progress.csv").write_text(
        "iter,return_mean,budget_eval_mean\n0,1.0,nan\n1,2.0,1234.5\n2,3.0,nan\n"
    )
    cfg = json.loads((flight / "config.json").read_text())
    cfg["trained_by"] = [{"git_revision": "a" * 40, "from_iteration": 0},
                         {"git_revision": "b" * 40, "from_iteration": 2}]  # fmt: skip
    (flight / "config.json").write_text(json.dumps(cfg))
    # and a Reacher one (λ = 1e-2) caught while its config.json is being rewritten
    torn = _run(tmp_path, "reacher", "gail", 11, 3, [0.0], lam=0.01)
    (torn / "eval.json").unlink()
    (torn / "checkpoint.pt").write_bytes(b"ckpt")
    (torn / "config.json").write_text('{"task": "rea')
    info = report.write_report(tmp_path)
    out = tmp_path / "report"
    assert info["runs"] == 7 and not info["problems"]
    rows = pd.read_csv(out / "in_flight.csv", dtype=str, keep_default_na=False).to_dict("records")
    assert rows == [
        {"task": "hopper", "run": "GAIL k=25 seed 0", "iterations done": "3 of 10",
         "last score": "1234.5", "time left": "",
         "trained by": "aaaaaaa (from 0), bbbbbbb (from 2)"},
        {"task": "reacher", "run": "gail-ent0.01 k=11 seed 3", "iterations done": "0 of ?",
         "last score": "", "time left": "", "trained by": ""},
    ]  # fmt: skip
    for name in ("table1", "table2", "table3_layout"):
        for ext in ("md", "csv", "tex"):
            assert (out / f"{name}.{ext}").stat().st_size > 0
    assert r"\toprule" in (out / "table3_layout.tex").read_text()
    header = (out / "table3.csv").read_text().splitlines()[0].split(",")
    assert {"task", "trajectories", "algo", "causal_entropy", "runs", "mean", "std",
            "paper_mean", "paper_std"} <= set(header)  # fmt: skip
    # Table 3's scaled columns, on the paper's Table 1 span (the band rule)
    t3 = pd.read_csv(out / "table3.csv")
    hopper = t3[(t3.task == "hopper") & (t3.algo == "gail")].set_index("trajectories")
    assert hopper.loc[4, "scaled"] == pytest.approx((3000.0 - 14.47) / (3571.38 - 14.47))
    assert hopper.loc[4, "paper_scaled"] == pytest.approx((3604.94 - 14.47) / (3571.38 - 14.47))
    assert np.isnan(hopper.loc[25, "scaled"])  # not run
    # Hopper's paper figures: random 14.47, expert 3571.38 (Table 1); our random = the paper's
    budget = pd.read_csv(out / "budget.csv").iloc[0]
    span = 3571.38 - 14.47
    assert (budget.task, budget.runs) == ("hopper", 1)
    assert budget["scaled at 20%"] == round(0.25 * 3557.0 / span, 3)  # the eval after 2 of 10
    assert budget["scaled at 50%"] == round(0.5 * 3557.0 / span, 3)
    assert budget["scaled at 100%"] == round(3557.0 / span, 3)
    for fig in ("figure1a", "figure1b", "figure_reacher", "budget_curves", "curves_cartpole"):
        assert (out / f"{fig}.png").stat().st_size > 1000 and (out / f"{fig}.pdf").exists()
    readme = (out / "README.md").read_text()
    assert "155.00 ± 5.00 (n=2) [2/7 runs]" in readme and "not run" in readme
    assert "GAIL k=25 seed 0" in readme.split("## In flight")[1]
    # the verdict's cell with no finished run says that one is on its way, and how far
    hopper25 = [r for r in (out / "verdict.md").read_text().splitlines()
                if r.startswith("| hopper | 25 | GAIL |")]  # fmt: skip
    assert hopper25 and ("| not run; in flight: 3 of 10 iterations, last budget-curve score "
                         "1234.50 |") in hopper25[0]  # fmt: skip
    if (out / "aggregate.md").exists():  # rliable installed: it names the resamples (conftest)
        assert "stratified bootstrap, 200 resamples." in (out / "aggregate.md").read_text()
    # once it has finished, a new report no longer lists it (nor keeps the old table)
    (flight / "checkpoint.pt").unlink()
    (torn / "checkpoint.pt").unlink()
    report.write_report(tmp_path)
    assert not (out / "in_flight.csv").exists()
    assert "Nothing in flight." in (out / "README.md").read_text()
    assert "| hopper | 25 | GAIL | not run |" in (out / "verdict.md").read_text()
    assert "imitate report" in readme
    reacher = (out / "table3_reacher.md").read_text()
    assert "-10.00 ± 0.00 (n=1; ± over 1 rollout) [1/7 runs]" in reacher and "-11.00" in reacher


def test_report_does_not_import_torch(tmp_path):
    _run(tmp_path, "cartpole", "gail", 1, 0, [200.0])
    code = (
        "import sys; from typer.testing import CliRunner; from imitate.cli.app import app; "
        f"r = CliRunner().invoke(app, ['report', '--results', {str(tmp_path)!r}]); "
        "assert r.exit_code == 0, r.output; assert 'torch' not in sys.modules; print('ok')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "ok", out.stderr


def test_report_on_missing_directory(tmp_path):
    from typer.testing import CliRunner

    from imitate.cli.app import app

    r = CliRunner().invoke(app, ["report", "--results", str(tmp_path / "nope")])
    assert r.exit_code == 1 and "does not exist" in r.output and "imitate run-all" in r.output
    (tmp_path / "empty").mkdir()
    r = CliRunner().invoke(app, ["report", "--results", str(tmp_path / "empty")])
    assert r.exit_code == 1 and "holds no experts, datasets or runs yet" in r.output
    assert "run `imitate run-all` first" in r.output and not (tmp_path / "empty/report").exists()
    (tmp_path / "a-file").write_text("")
    r = CliRunner().invoke(app, ["report", "--results", str(tmp_path / "a-file")])
    assert r.exit_code == 1 and "a-file is not a directory" in r.output


def test_a_bad_bootstrap_resample_count_is_one_line_and_writes_nothing(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from imitate.cli.app import app

    _run(tmp_path, "cartpole", "gail", 1, 0, [200.0])
    monkeypatch.setenv("IMITATE_BOOTSTRAP_REPS", "lots")
    for argv in (["report"], ["run-all", "--tasks", "cartpole", "--preset", "smoke"]):
        r = CliRunner().invoke(app, [*argv, "--results", str(tmp_path)])
        assert r.exit_code == 1 and r.output.strip().splitlines()[-1] == (
            "error: IMITATE_BOOTSTRAP_REPS='lots': expected a positive whole number of resamples"
        )
        assert not (tmp_path / "report").exists() and not (tmp_path / "runs-smoke").exists()


@pytest.mark.parametrize("name", ["table1", "table2"])
def test_tables_name_every_task(tmp_path, name):
    df = (
        report.table1(tmp_path)
        if name == "table1"
        else report.table2(report.collect(tmp_path).runs)
    )
    assert len(df) == 9


def test_cost_table_projects_each_paper_block_from_measured_runs(tmp_path):
    for seed, secs in enumerate((40.0, 60.0)):  # two GAIL CartPole runs at the paper's budget
        d = _run(tmp_path, "cartpole", "gail", 1, seed, [200.0])
        (d / "eval.json").write_text(json.dumps({"returns": [200.0], "env_steps": 1_500_000}))
        (d / "wall.json").write_text(json.dumps({"train_s": secs, "env_steps": 1_500_000}))
    d = _run(tmp_path, "cartpole", "fem", 1, 0, [200.0], iterations=61)  # smaller budget: no
    (d / "wall.json").write_text(json.dumps({"train_s": 5.0, "env_steps": 300_000}))
    expert = tmp_path / "experts" / "cartpole"
    expert.mkdir(parents=True)
    (expert / "eval.json").write_text(json.dumps({"returns": [200.0]}))
    (expert / "wall.json").write_text(json.dumps({"train_s": 10.0, "env_steps": 500_000}))
    cost = report.cost_table(tmp_path, report.collect(tmp_path).runs).set_index(["task", "run"])
    gail = cost.loc[("cartpole", "GAIL")]
    # 28 runs in the paper grid (4 sizes x 7 seeds) at a mean of 50 s: 28 x 50 / 3600 core-hours
    assert (gail.runs_measured, gail.grid_runs, gail.mean_s_per_run) == (2, 28, 50.0)
    assert gail.env_steps_per_s == 30_000 and gail.block_core_h == round(28 * 50 / 3600, 2)
    # what the two measured runs took, and their spread
    assert gail.measured_core_h == round(100 / 3600, 2) and gail.range_s_per_run == "40-60"
    assert cost.loc[("cartpole", "FEM")].block_core_h == "not measured"
    assert cost.loc[("cartpole", "FEM")].measured_core_h == 0.0
    assert cost.loc[("cartpole", "expert")].env_steps_per_s == 50_000
    assert cost.loc[("humanoid", "GAIL")].grid_runs == 3


def test_the_cpu_of_a_run_is_its_one_model_several_after_a_change_or_unrecorded():
    from imitate.store.lineage import cpu_of

    a, b = {"versions": {"cpu": "A"}}, {"versions": {"cpu": "B"}}
    assert cpu_of({"trained_by": [a, {"versions": {"cpu": "A", "torch": "2"}}]}) == "A"
    assert cpu_of({"trained_by": [a, b]}) == "several"
    assert cpu_of({"trained_by": [{"git_revision": "x"}, b]}) == "several"  # one unrecorded
    # a run's only entry without versions: the config's own versions wrote it
    assert cpu_of({"versions": {"cpu": "B"}, "trained_by": [{"git_revision": "x"}]}) == "B"
    assert cpu_of({"versions": {"torch": "2"}}) == "unrecorded" == cpu_of({})
    # with family/model and ISA where every stretch recorded them (where it was recorded)
    z3, z4 = ({"versions": {"cpu": "E", "cpu_id": i}} for i in ("25/1 avx2", "25/17 avx512f"))
    assert cpu_of({"trained_by": [z4, z4]}) == "E (25/17 avx512f)"
    assert cpu_of({"trained_by": [z3, z4]}) == "several"
    assert cpu_of({"trained_by": [{"versions": {"cpu": "E"}}, z4]}) == "E"  # id unknown at first


def test_cost_by_cpu_splits_each_block_by_the_cpu_model_that_trained_its_runs(tmp_path):
    a, b = {"versions": {"cpu": "A"}}, {"versions": {"cpu": "B"}}
    for seed, (secs, lineage) in enumerate([(40.0, [a]), (60.0, [a]), (100.0, [a, b]),
                                            (30.0, None)]):  # fmt: skip
        d = _run(tmp_path, "cartpole", "gail", 1, seed, [200.0])
        cfg = json.loads((d / "config.json").read_text())
        (d / "config.json").write_text(
            json.dumps(cfg | ({"trained_by": lineage} if lineage else {}))
        )
        (d / "eval.json").write_text(json.dumps({"returns": [200.0], "env_steps": 1_500_000}))
        (d / "wall.json").write_text(json.dumps({"train_s": secs, "env_steps": 1_500_000}))
    d = _run(tmp_path, "cartpole", "fem", 1, 0, [200.0], iterations=61)  # smaller budget: no
    (d / "wall.json").write_text(json.dumps({"train_s": 5.0, "env_steps": 300_000}))
    d = _run(tmp_path, "cartpole", "bc", 1, 0, [200.0], iterations=1001)  # no TRPO: no
    (d / "wall.json").write_text(json.dumps({"train_s": 5.0, "env_steps": 0}))
    by = report.cost_by_cpu(report.collect(tmp_path).runs)
    assert by[["task", "run", "cpu", "runs"]].values.tolist() == [
        ["cartpole", "GAIL", "A", 2], ["cartpole", "GAIL", "several", 1],
        ["cartpole", "GAIL", "unrecorded", 1]]  # fmt: skip
    first = by.iloc[0]
    assert (first.mean_s_per_run, first.range_s_per_run, first.env_steps_per_s) == (
        50.0, "40-60", 30_000)  # fmt: skip
    assert report.cost_by_cpu(report.collect(tmp_path / "none").runs).empty
    # another expert source's runs cost the same and get rows of their own
    every = report.collect(tmp_path).runs
    theirs = every[(every.algo == "gail") & (every.seed < 2)]  # the two of CPU A
    both = report.cost_by_cpu(report.collect(tmp_path).runs, {"authors'": theirs})
    assert both[["run", "experts", "cpu", "runs"]].values.tolist()[-1] == [
        "GAIL", "authors'", "A", 2]  # fmt: skip
    assert list(both.experts).count("ours") == 3


def test_sweeps_table_counts_overlapping_sweeps_once(tmp_path):
    d = tmp_path / "runs" / "sweeps"
    d.mkdir(parents=True)
    spans = [("2026-01-01T10:00:00+00:00", "2026-01-01T11:00:00+00:00"),
             ("2026-01-01T10:30:00+00:00", "2026-01-01T12:00:00+00:00"),  # overlaps the first
             ("2026-01-02T10:00:00+00:00", "2026-01-02T10:30:00+00:00")]  # fmt: skip
    for i, (a, b) in enumerate(spans):
        (d / f"{i}.json").write_text(json.dumps({
            "started": a, "updated": b, "wall_s": 3600.0, "status": "finished",
            "git_revision": "abc", "options": {"tasks": ["cartpole"], "jobs": 1},
            "counts": {"done": 3, "failed": 0}}))  # fmt: skip
    (d / "broken.json").write_text("{")
    table, wall_s = report.sweeps_table(tmp_path)
    assert len(table) == 3 and wall_s == 2.5 * 3600  # 10:00-12:00 and 10:00-10:30
    empty, none = report.sweeps_table(tmp_path / "nowhere")
    assert empty.empty and none == 0.0


def test_table1_takes_random_scores_of_tasks_without_a_dataset(tmp_path):
    (tmp_path / "data" / "ant").mkdir(parents=True)
    (tmp_path / "data" / "ant" / "random.json").write_text(
        json.dumps({"policy": "random", "mean": -60.0, "std": 30.0, "episodes": 50})
    )
    row = report.table1(tmp_path).set_index("task").loc["ant"]
    assert row["random (ours)"] == "-60.00 ± 30.00" and row["expert (ours)"] == "not run"
    assert row["expert scaled (ours vs paper)"] == "not run"


def _expert(results: Path, task: str, iters: int, done: bool, policy: bytes = b"w1") -> Path:
    d = results / "experts" / task
    d.mkdir(parents=True, exist_ok=True)
    rows = "".join(f"{i},{50000 * (i + 1)}\n" for i in range(iters))
    (d / "progress.csv").write_text("iter,env_steps\n" + rows)
    (d / "config.json").write_text(json.dumps({"trpo": {"iterations": 501}}))
    (d / "policy.pt").write_bytes(policy)
    if done:
        (d / "eval.json").write_text('{"returns": [1.0]}')
    return d


def test_table1_says_how_far_each_expert_trained_and_flags_stale_datasets(tmp_path):
    import hashlib

    _expert(tmp_path, "ant", 276, done=False)
    _expert(tmp_path, "hopper", 501, done=True)
    walker = _expert(tmp_path, "walker", 501, done=True)  # the registry now asks for 1001
    for task, sha in (("hopper", hashlib.sha256(b"w1").hexdigest()), ("walker", "f" * 64)):
        data = tmp_path / "data" / task
        data.mkdir(parents=True)
        (data / "meta.json").write_text(json.dumps({"expert_sha256": sha}))
        t1 = {"expert": {"mean": 3000.0, "std": 1.0}, "random": {"mean": 10.0, "std": 1.0}}
        (data / "table1.json").write_text(json.dumps(t1))
    t1 = report.table1(tmp_path).set_index("task")
    col = t1["expert training (ours)"]
    assert col["ant"] == "in training: 13.8M steps (276 of 501 iterations)"
    assert col["hopper"] == "25.1M steps (501 iterations)"
    assert col["walker"] == "25.1M steps (501 iterations); the registry now asks for 1001"
    assert col["cartpole"] == "not run"
    assert t1.loc["hopper", "expert (ours)"] == "3000.00 ± 1.00"
    assert t1.loc["walker", "expert (ours)"] == "3000.00 ± 1.00 (dataset of an earlier expert)"
    (walker / "progress.csv").write_text("garbage\n")
    assert report.table1(tmp_path).set_index("task").loc["walker", "expert training (ours)"] == (
        "not run"
    )


def test_expert_curves_figure_survives_an_unreadable_progress_file(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    good = _expert(tmp_path, "hopper", 3, done=True)
    (good / "progress.csv").write_text("iter,env_steps,return_mean\n0,5,1.0\n1,10,2.0\n")
    (_expert(tmp_path, "ant", 3, done=False) / "progress.csv").write_text("")
    (tmp_path / "out").mkdir()
    paths = figures._expert_curves(tmp_path, tmp_path / "out", plt)
    assert [p.name for p in paths] == ["experts.png", "experts.pdf"]
    assert paths[0].stat().st_size > 1000


def test_stale_runs_are_left_out_of_the_tables_and_counted(tmp_path):
    # GIVEN two GAIL CartPole runs at k=1, one made by the algorithm's version 1 (before the
    # fidelity fixes), WHEN the report is written, THEN the cell holds the current run only.
    _run(tmp_path, "cartpole", "gail", 1, 0, [200.0])
    _run(tmp_path, "cartpole", "gail", 1, 1, [10.0], version=1)
    got = report.collect(tmp_path)
    assert sorted(got.runs.stale) == ["", "older algorithm"]
    report.write_report(tmp_path)
    t3 = pd.read_csv(tmp_path / "report/table3.csv")
    cell = t3[(t3.task == "cartpole") & (t3.algo == "gail") & (t3.trajectories == 1)].iloc[0]
    assert (cell.runs, cell["mean"]) == (1, 200.0)
    text = (tmp_path / "report/README.md").read_text()
    assert (
        "1 finished runs are stale and left out of every table and figure (1 older algorithm)"
        in text
    )


def test_the_verdict_sets_each_cell_beside_its_run_on_the_authors_experts(tmp_path):
    # GIVEN CartPole GAIL at k=1 on our expert and on the authors', and a stale run of theirs
    _run(tmp_path, "cartpole", "gail", 1, 0, [150.0])
    _run(tmp_path / "authors", "cartpole", "gail", 1, 0, [200.0])
    _run(tmp_path / "authors", "cartpole", "gail", 1, 1, [10.0], version=1)
    info = report.write_report(tmp_path)
    # THEN the verdict (the README's block) carries their cell, its stale run left out
    row = next(line for line in info["verdict"].splitlines() if "| cartpole | 1 | GAIL |" in line)
    assert row.endswith("| 200.00 ± 0.00 [1], in band |")
    assert "| not run |" in next(line for line in info["verdict"].splitlines()
                                 if "| cartpole | 10 | GAIL |" in line)  # fmt: skip
    assert "datasets sampled by the paper's rule), 1 cell has runs; 1 of them" in info["verdict"]
    assert (tmp_path / "report/verdict.md").read_text().strip() == info["verdict"].strip()
    # AND without an authors' tree there is no such column
    plain = tmp_path / "plain"
    _run(plain, "cartpole", "gail", 1, 0, [150.0])
    assert "authors" not in report.write_report(plain)["verdict"]


def test_ordering_study_sits_beside_the_default_cells(tmp_path):
    # GIVEN default Acrobot BC runs, two start-order runs under results/ordering and the
    # start-order dataset whose first trajectory returns -70, THEN the study's row shows both.
    _run(tmp_path, "acrobot", "bc", 1, 0, [-80.0], iterations=1001)
    data = tmp_path / "ordering/data/acrobot"
    data.mkdir(parents=True)
    np.savez(data / "demos.npz", lengths=np.array([2, 1]), rewards=np.array([-30.0, -40.0, -1.0]))
    for seed, ret in ((0, -100.0), (1, -120.0)):
        d = _run(tmp_path / "ordering", "acrobot", "bc", 1, seed, [ret], iterations=1001)
        cfg = json.loads((d / "config.json").read_text())
        cfg["dataset"] = {"sha256": file_sha256(data / "demos.npz")}  # trained on this file
        (d / "config.json").write_text(json.dumps(cfg))
    report.write_report(tmp_path)
    t = pd.read_csv(tmp_path / "report/ordering.csv")
    row = t[(t.task == "acrobot") & (t.algo == "bc") & (t.trajectories == 1)].iloc[0]
    assert row["finish (runs)"] == "-80.00 ± 0.00 [1]"
    assert row["start (runs)"] == "-110.00 ± 10.00 [2]"
    assert row["start: first-k return"] == -70.0
    assert row["paper"] == "-130.60 ± 36.10"
    assert "how much of the small-data cells" in (tmp_path / "report/README.md").read_text()


def test_expert_gain_over_the_last_100_iterations(tmp_path):
    # The rule: train an expert on while its batch return rises > 3% per 100 iterations.
    path = tmp_path / "progress.csv"
    path.write_text("iter,return_mean\n" + "".join(f"{i},{i}\n" for i in range(140)))
    # the last 20 iterations average 129.5, the 20 a hundred earlier 29.5
    assert tables.expert_gain(path) == pytest.approx(100 / 29.5)
    path.write_text("iter,return_mean\n" + "".join(f"{i},{-50}\n" for i in range(140)))
    assert tables.expert_gain(path) == 0.0
    path.write_text("iter,return_mean\n" + "".join(f"{i},{i}\n" for i in range(119)))
    assert tables.expert_gain(path) is None  # too short to compare
    assert tables.expert_gain(tmp_path / "missing.csv") is None


def test_figure_points_are_scaled_with_table3s_population_std():
    # Three runs at k=4 and one at k=11, scaled with random -> 0 and expert 100 -> 1.
    runs = pd.DataFrame({"trajectories": [4, 4, 4, 11], "mean_return": [50.0, 70.0, 90.0, 40.0]})
    pts = figures.scaled_points(runs, (0.0, 100.0))
    assert pts.loc[4, "mean"] == pytest.approx(0.7) and pts.loc[4, "count"] == 3
    assert pts.loc[4, "std"] == pytest.approx(np.std([0.5, 0.7, 0.9]))  # ddof 0, as Table 3
    assert (pts.loc[11, "mean"], pts.loc[11, "std"], pts.loc[11, "count"]) == (0.4, 0.0, 1)


def test_rank_sum_exact_p_values_by_hand():
    from imitate.report.study import rank_sum_greater

    # every x above every y: W = 4 + 5 + 6, and 1 of the C(6, 3) = 20 splits reaches it
    assert rank_sum_greater([4.0, 5.0, 6.0], [1.0, 2.0, 3.0]) == (15.0, 0.05)
    # 7 runs against 7, all above: 1 / C(14, 7) = 1 / 3432, the smallest p the paper's
    # Reacher cells allow
    w, p = rank_sum_greater([float(v) for v in range(8, 15)], [float(v) for v in range(1, 8)])
    assert w == sum(range(8, 15)) and p == pytest.approx(1 / 3432)
    # ties take their mean rank: ranks 1.5, 1.5, 3.5, 3.5; the 6 splits' sums are
    # 3, 5, 5, 5, 5, 7, so W = 5 is reached by 5 of 6
    assert rank_sum_greater([1.0, 2.0], [1.0, 2.0]) == (5.0, pytest.approx(5 / 6))
    # all below: every split reaches W, p = 1
    assert rank_sum_greater([1.0, 2.0], [3.0, 4.0])[1] == 1.0


def test_rank_sum_normal_approximation_beyond_the_exact_limit():
    from imitate.report.study import rank_sum_greater

    # 25 + 25 runs: C(50, 25) splits, too many to count. No ties: W = 25 x 26 / 2 + 25^2 when
    # all x exceed all y, the mean is 25 x 51 / 2 = 637.5, the variance 25 x 25 x 51 / 12.
    x, y = [float(v) for v in range(26, 51)], [float(v) for v in range(1, 26)]
    w, p = rank_sum_greater(x, y)
    z = (w - 637.5 - 0.5) / np.sqrt(25 * 25 * 51 / 12)
    assert w == 950.0 and p == pytest.approx(0.5 * math.erfc(z / np.sqrt(2)))
    assert rank_sum_greater(y, x)[1] == pytest.approx(1.0)


@pytest.mark.parametrize("x,y", [([], [1.0]), ([1.0], []), ([np.nan], [1.0]), ([1.0], [np.inf])])
def test_rank_sum_bad_input(x, y):
    from imitate.report.study import rank_sum_greater

    with pytest.raises(ValueError, match="rank-sum test needs"):
        rank_sum_greater(x, y)


def test_causal_entropy_test_in_the_report(tmp_path):
    # GIVEN 3 GAIL Reacher runs at k=4 for lambda = 0 and 3 for lambda = 1e-3 that all score
    # higher, and lambda = 1e-2 runs at k=11 with no lambda = 0 runs to compare with
    for seed, (base, reg) in enumerate(((-40.0, -10.0), (-50.0, -12.0), (-45.0, -11.0))):
        _run(tmp_path, "reacher", "gail", 4, seed, [base], iterations=201, batch=50000)
        _run(tmp_path, "reacher", "gail", 4, seed, [reg], lam=1e-3, iterations=201, batch=50000)
    _run(tmp_path, "reacher", "gail", 11, 0, [-6.0], lam=1e-2, iterations=201, batch=50000)
    report.write_report(tmp_path)
    t = pd.read_csv(tmp_path / "report/reacher_entropy_test.csv")
    # THEN one row, k=4 lambda=1e-3: ranks 4, 5, 6 of 6, p = 1 / C(6, 3)
    assert len(t) == 1
    row = t.iloc[0]
    assert (row["dataset size"], row["runs (λ)"], row["runs (λ=0)"]) == (4, 3, 3)
    assert row["rank sum W"] == 15 and row["p (λ beats λ=0)"] == 0.05
    assert (row["median (λ)"], row["median (λ=0)"], row["paper"]) == (-11.0, -45.0, "p < .05")
    assert "one-sided Wilcoxon rank-sum" in (tmp_path / "report/README.md").read_text()
