"""imitate diagnose: a cell's runs summarised with exact numbers, stale runs left out, bad input."""

import json

import numpy as np
import pandas as pd
from typer.testing import CliRunner

from imitate.cli.app import app
from imitate.registry.tasks import ALGO_VERSIONS, get_task
from imitate.report.diagnose import config_differences, diagnose, registry_config
from imitate.stages.demos import Dataset, save_dataset
from imitate.store.runs import file_sha256

HOPPER = get_task("hopper")


def _results(tmp):
    """Hopper GAIL k=4: 2 current runs (one at max_kl 0.02), a stale one, an unfinished one."""
    data = tmp / "data" / "hopper"
    data.mkdir(parents=True)
    lengths = np.array([1000, 600, 1000, 1000, 1000])
    per_step = [3.5, 2.0, 3.6, 3.4, 1.0]
    rewards = np.concatenate([np.full(n, r) for n, r in zip(lengths, per_step, strict=True)])
    n = int(lengths.sum())
    save_dataset(data / "demos.npz", Dataset(
        "hopper", obs=np.zeros((n, HOPPER.obs_dim), np.float32),
        acts=np.zeros((n, HOPPER.act_dim)), rewards=rewards, lengths=lengths,
        terminated=lengths < 1000, truncated=lengths == 1000))  # fmt: skip
    (data / "table1.json").write_text(json.dumps({
        "random": {"mean": 10.0, "std": 1.0}, "expert": {"mean": 3010.0, "std": 5.0}}))  # fmt: skip
    digest = file_sha256(data / "demos.npz")
    cell = tmp / "runs" / "hopper" / "gail" / "trajs-4"
    for seed, mean in enumerate([3600.0, 3500.0, 100.0, None]):
        run = cell / f"seed-{seed}"
        run.mkdir(parents=True)
        cfg = {"task": "hopper", "algo": "gail", "trajectories": 4, "seed": seed,
               "causal_entropy": 0.0, "algo_version": ALGO_VERSIONS["gail"] - (seed == 2),
               "dataset": {"sha256": digest}, **registry_config(HOPPER, "gail", 0.0),
               "trained_by": [{"git_revision": "abcdef0123", "from_iteration": 0}]}  # fmt: skip
        if seed == 1:
            cfg["trpo"] = {**cfg["trpo"], "max_kl": 0.02}
        (run / "config.json").write_text(json.dumps(cfg))
        if mean is None:
            continue
        # 48 rollouts reach the horizon, 2 end early
        rets = [mean] * 48 + [50.0, 70.0]
        (run / "eval.json").write_text(json.dumps({
            "returns": rets, "lengths": [1000] * 48 + [30, 90],
            "mean": float(np.mean(rets)), "std": float(np.std(rets))}))  # fmt: skip
        it = np.arange(201)
        prog = pd.DataFrame({"iter": it, "return_mean": 10.0 * it + 100.0,
                             "entropy": 4.0 - it / 50, "disc_acc_expert": 0.5 + it / 400,
                             "disc_acc_policy": 0.9 - it / 1000,
                             "budget_eval_mean": np.where(it % 25 == 24, it * 1.0, np.nan),
                             })  # fmt: skip
        prog.to_csv(run / "progress.csv", index=False)
    return tmp


def test_diagnose_gives_the_cell_the_runs_and_their_curves_exactly(tmp_path):
    text = diagnose(_results(tmp_path), HOPPER, "gail", 4)
    lines = text.splitlines()
    m0, m1 = np.mean([3600.0] * 48 + [50, 70]), np.mean([3500.0] * 48 + [50, 70])
    ours = (m0 + m1) / 2
    # the stale seed-2 and the unfinished seed-3 are not in the cell; std across the 2 runs
    # the band: 5% of the paper's expert - random, (3571.38 - 14.47) / 20 = 177.85 > 2 x 18.85
    assert lines[2].startswith(f"- ours: {ours:.2f} +/- {abs(m0 - m1) / 2:.2f} over 2 runs; "
                               "paper 3604.94 +/- 18.85 (band +/- 177.8): OUTSIDE the band, "
                               f"{ours - 3604.94:+.2f}")  # fmt: skip
    assert f"scaled {(ours - 10.0) / (3571.38 - 14.47):.2f} (paper's 1.01)" in lines[2]
    assert lines[2].endswith(f"{(ours - 10.0) / 3000.0:.2f} on our expert dataset's scale")
    assert lines[3] == ("- dataset: the first 4 trajectories return 3500.0, 1200.0, "
                        "3600.0, 3400.0 (mean 2925.00); 3 of 4 run 1000 steps, the shortest "
                        "600")  # fmt: skip
    # the median of 48 x 3600 and two short rollouts is 3600
    assert "over 50 rollouts (median 3600.0); 48 reach 1000 steps" in text
    assert (f"- seed-0 (trained by abcdef0 from 0): eval {m0:.2f} +/- " in text
            and "48 reach 1000 steps (returns 3600.0 to 3600.0, mean 3600.0), 2 end early "
                "(lengths 30-90, returns 50.0 to 70.0)" in text)  # fmt: skip
    assert "  - budget curve (10 deterministic episodes): it24=24.0, it49=49.0, it99=99.0, " \
           "it149=149.0, it199=199.0" in text  # fmt: skip
    # gain over the last 100 iterations, on 20-iteration means: (2005 - 1005) / 1005
    assert f"last 100 iterations {100 * 1000 / 1005:+.1f}%" in text
    assert "policy entropy: 4.00 -> 0.00" in text
    assert "discriminator accuracy from iteration 25: expert 0.56-1.00, policy 0.70-0.88" in text
    assert text.count("configuration: as the registry gives today (protocol)") == 2  # seeds 0, 2
    assert "configuration: differs from the registry: trpo.max_kl: 0.02 (registry 0.01)" in text
    assert "- seed-2 [STALE: older algorithm]" in text and "- seed-3: not finished" in text


def test_config_differences_reads_old_configs_as_the_sweep_does():
    today = registry_config(HOPPER, "gail", 0.0)
    # a config written before the sampler and the discriminator were recorded apart
    old = {"algo": "gail", **today, "trpo": {**today["trpo"], "backend": "gymnasium",
                                             "num_envs": 16}}  # fmt: skip
    del old["sampler"], old["gail"]
    assert config_differences(old, today) == []
    assert config_differences({**today, "env_id": "Hopper-v1"}, today) == [
        "env_id: Hopper-v1 (registry Hopper-v5)"]  # fmt: skip


def test_diagnose_bad_input_is_one_line(tmp_path):
    runner = CliRunner()
    for args, says in [
        (["gail", "hopper", "--trajectories", "11"], "no runs of gail hopper k=11"),
        (["gail", "pong", "--trajectories", "4"], "unknown task 'pong'"),
        (["dagger", "hopper", "--trajectories", "4"], "unknown algorithm 'dagger'"),
        (["gail", "hopper", "--trajectories", "0"], "--trajectories must be positive"),
    ]:
        res = runner.invoke(app, ["diagnose", *args, "--results", str(tmp_path)])
        lines = [x for x in res.output.splitlines() if x.strip()]
        assert res.exit_code == 1 and len(lines) == 1 and says in lines[0], res.output
    _results(tmp_path)
    res = runner.invoke(app, ["diagnose", "gail", "hopper", "--trajectories", "4",
                              "--results", str(tmp_path)])  # fmt: skip
    assert res.exit_code == 0 and "over 2 runs" in res.output


def _bc_cell(results, returns, lengths):
    """A one-run BC cell of Hopper k=4 beside ``_results``' GAIL cell; returns the run's dir."""
    run = results / "runs" / "hopper" / "bc" / "trajs-4" / "seed-0"
    run.mkdir(parents=True)
    cfg = json.loads((results / "runs/hopper/gail/trajs-4/seed-0/config.json").read_text())
    cfg = {k: v for k, v in cfg.items() if k not in ("trpo", "gail")}
    cfg.update(algo="bc", algo_version=ALGO_VERSIONS["bc"], **registry_config(HOPPER, "bc", 0.0))
    (run / "config.json").write_text(json.dumps(cfg))
    (run / "eval.json").write_text(json.dumps({"returns": returns, "lengths": lengths,
                                               "mean": float(np.mean(returns)),
                                               "std": float(np.std(returns))}))  # fmt: skip
    return run


def test_diagnose_a_bc_cell_shows_its_validation_curve(tmp_path):
    results = _results(tmp_path)
    run = _bc_cell(results, [400.0, 600.0], [90, 150])
    curve = {"step": [0, 1000, 2000], "train_nll": [3.0, 1.0, -2.0], "val_score": [-9, -1.5, -2.5]}
    pd.DataFrame(curve).to_csv(run / "progress.csv", index=False)
    text = diagnose(results, HOPPER, "bc", 4)
    assert "- ours: 500.00 +/- 100.00 over its rollouts (1 run); paper 394.99" in text
    assert "0 reach 1000 steps, 2 end early (lengths 90-150, returns 400.0 to 600.0)" in text
    assert ("BC validation score: -9.000 (step 0) -> best -1.500 at step 1000 of 2000; train "
            "NLL -2.000 at the end") in text  # fmt: skip
    assert "configuration: as the registry gives today (protocol)" in text


def test_diagnose_names_a_missing_or_corrupt_dataset_and_still_reports_the_runs(tmp_path):
    results = _results(tmp_path)
    demos = results / "data" / "hopper" / "demos.npz"
    demos.write_bytes(b"not a zip")
    lines = diagnose(results, HOPPER, "gail", 4).splitlines()
    assert lines[3].startswith(f"- dataset: corrupt dataset {demos}")
    # the runs are still listed; their recorded dataset hash no longer matches the file
    assert any(x.startswith("- seed-0 [STALE: dataset resampled] (trained by") for x in lines)
    demos.unlink()
    lines = diagnose(results, HOPPER, "gail", 4).splitlines()
    assert lines[3] == f"- dataset: missing dataset {demos}; run `imitate sample-data hopper`"


def test_diagnose_all_writes_every_cell_outside_the_band_and_only_those(tmp_path):
    from imitate.report import writer as report

    results = _results(tmp_path)
    _bc_cell(results, [500.0], [1000])  # paper 394.99, band 177.85: inside
    res = CliRunner().invoke(app, ["diagnose", "--all", "--results", str(results)])
    out = results / "report" / "diagnoses.md"
    assert res.exit_code == 0, res.output
    assert res.output.strip() == f"1 cell outside the paper's band, diagnosed: {out}"
    text = out.read_text()
    # the GAIL cell (2 current runs, 195 below the paper's 3604.94) and nothing else: each
    # section is the one-cell diagnosis, one heading level down
    assert "\n#" + diagnose(results, HOPPER, "gail", 4) + "\n" in text
    assert text.count("\n## ") == 1 and "BC hopper" not in text
    m0, m1 = np.mean([3600.0] * 48 + [50, 70]), np.mean([3500.0] * 48 + [50, 70])
    m = (m0 + m1) / 2
    assert (f"| hopper | 4 | GAIL | 2 | {m:.2f} ± {abs(m0 - m1) / 2:.2f} | 3604.94 ± 18.85 | "
            f"± 177.85 | {m - 3604.94:+.2f} |") in text  # fmt: skip
    # the report lists the same cells, and drops its list once none is outside (these
    # progress.csv files have no env_steps column: the report leaves them out of the curves)
    report.write_report(results)
    readme = (results / "report" / "README.md").read_text()
    assert "## Cells outside the paper's band" in readme and "`imitate diagnose --all" in readme
    far = pd.read_csv(results / "report" / "outside_band.csv")
    assert far[["task", "dataset size", "algorithm", "runs"]].values.tolist() == [
        ["hopper", 4, "GAIL", 2]]  # fmt: skip
    for seed in (0, 1):
        (results / "runs/hopper/gail/trajs-4" / f"seed-{seed}" / "eval.json").unlink()
    report.write_report(results)
    assert not (results / "report" / "outside_band.csv").exists()
    res = CliRunner().invoke(app, ["diagnose", "--all", "--results", str(results),
                                   "--out", str(tmp_path / "d.md")])  # fmt: skip
    assert res.exit_code == 0 and res.output.startswith("0 cells outside"), res.output
    assert "are outside the band" in (tmp_path / "d.md").read_text()


def test_diagnose_all_bad_input_is_one_line(tmp_path):
    runner = CliRunner()
    for args, says in [
        (["--all"], f"no runs under {tmp_path / 'runs'}"),
        (["gail", "--all"], "--all diagnoses every cell outside the band: give it no ALGO"),
        (["--all", "--trajectories", "4"], "give it no ALGO, TASK or --trajectories"),
        (["gail", "hopper"], "give ALGO TASK --trajectories K (one cell), or --all"),
        ([], "give ALGO TASK --trajectories K (one cell), or --all"),
        (["gail", "hopper", "--trajectories", "4", "--out", "x.md"], "--out goes with --all"),
    ]:
        res = runner.invoke(app, ["diagnose", *args, "--results", str(tmp_path)])
        lines = [x for x in res.output.splitlines() if x.strip()]
        assert res.exit_code == 1 and len(lines) == 1 and says in lines[0], res.output
    _results(tmp_path)
    res = runner.invoke(app, ["diagnose", "--all", "--results", str(tmp_path),
                              "--out", str(tmp_path)])  # fmt: skip
    assert res.exit_code == 1 and "is a directory; give a file name" in res.output


def test_diagnose_sets_a_runs_reward_terms_beside_its_experts(tmp_path):
    from imitate.stages.components import write_components

    results = _results(tmp_path)
    rec = {"episodes": 2, "returns": [1.0, 3.0], "lengths": [9, 9], "outside_bounds": 0.5,
           "mean_abs_action": 1.25, "terms": {"reward_forward": [4.0, 6.0],
                                              "reward_ctrl": [-3.0, -3.0]}}  # fmt: skip
    write_components(results / "runs/hopper/gail/trajs-4/seed-0", rec)
    assert "reward terms of" not in diagnose(results, HOPPER, "gail", 4)  # no expert's yet
    write_components(results / "experts/hopper", {**rec, "outside_bounds": 0.1})
    text = diagnose(results, HOPPER, "gail", 4)
    assert ("  - reward terms of this run (2 episodes): forward 5, ctrl -3; 50% of action "
            "components outside the bounds, mean |a| 1.25") in text  # fmt: skip
    assert "  - reward terms of its expert (2 episodes): forward 5, ctrl -3; 10% of" in text


def test_diagnose_sets_the_cell_on_the_authors_data_beside_ours_with_its_verdict(tmp_path):
    from imitate.report.reference import expert_verdict

    # the decision rule, every case
    assert expert_verdict(True, False) == "data"
    assert expert_verdict(False, False) == "algorithm"
    assert expert_verdict(True, True) == "both in band"
    assert expert_verdict(False, True) == "ours only in band"
    assert expert_verdict(None, False) == expert_verdict(True, None) == "open"
    results = _results(tmp_path)
    assert "on the authors' experts" not in diagnose(results, HOPPER, "gail", 4)  # none imported
    (results / "authors/experts/hopper").mkdir(parents=True)
    line = diagnose(results, HOPPER, "gail", 4).splitlines()[3]
    assert line == "- on the authors' experts: not run; verdict: open"
    _results(results / "authors")  # the same two current runs there: 3458.4 and 3362.4
    line = diagnose(results, HOPPER, "gail", 4).splitlines()[3]
    assert line == (f"- on the authors' experts: 3410.40 over 2 runs ({results / 'authors'}): "
                    "OUTSIDE the band, -194.54; verdict: algorithm")  # fmt: skip
    # a paper-recipe tree with the task gets its own line, after the authors'
    (results / "paper-recipe/experts/hopper").mkdir(parents=True)
    lines = diagnose(results, HOPPER, "gail", 4).splitlines()
    assert lines[4] == "- on our experts at the authors' recipe: not run; verdict: open"


def test_diagnose_sets_the_first_k_among_the_datasets_draws(tmp_path):
    results = _results(tmp_path)
    _results(results / "authors")
    (results / "authors/experts/hopper").mkdir(parents=True)
    for root in (results, results / "authors"):
        d = root / "data/hopper"
        (d / "meta.json").write_text(json.dumps({"demos_sha256": "abc"}))
        # four draws whose first 4 average 2000, 2500, 3000, 3500; the dataset's first 4, 2925
        draws = [[m] * 5 for m in (2000.0, 2500.0, 3000.0, 3500.0)]
        dataset = {"demos_sha256": "abc", "returns": [3500, 1200, 3600, 3400, 3000]}
        rec = {"returns": draws, "dataset": dataset}
        (d / "draws.json").write_text(json.dumps(rec))
    lines = diagnose(results, HOPPER, "gail", 4).splitlines()
    assert lines[4].endswith("600; that mean is at or above 50.0% of 4 draws of its expert "
                             "(`imitate draws`: median 2750.00, 95% within 2037.50 to "
                             "3462.50)")  # fmt: skip
    assert "verdict: algorithm; its dataset's first-k mean is at or above 50.0% of 4" in lines[3]
    (results / "data/hopper/meta.json").write_text(json.dumps({"demos_sha256": "new"}))
    assert "draws" not in diagnose(results, HOPPER, "gail", 4).splitlines()[4]  # earlier data


def test_diagnose_tests_a_classic_cells_runs_against_the_authors_own(tmp_path):
    # CartPole GAIL k=1: six runs at 200 and one collapsed, on ours and on the authors' data;
    # the authors' own 7 runs (their raw results) all score 200
    cartpole = get_task("cartpole")
    for tree in (tmp_path, tmp_path / "authors"):
        for seed, mean in enumerate([200.0] * 6 + [31.0]):
            run = tree / "runs" / "cartpole" / "gail" / "trajs-1" / f"seed-{seed}"
            run.mkdir(parents=True)
            (run / "config.json").write_text(json.dumps({
                "task": "cartpole", "algo": "gail", "trajectories": 1, "seed": seed,
                "causal_entropy": 0.0, "algo_version": ALGO_VERSIONS["gail"],
                **registry_config(cartpole, "gail", 0.0)}))  # fmt: skip
            ev = {"returns": [mean] * 50, "lengths": [int(mean)] * 50, "mean": mean, "std": 0.0}
            (run / "eval.json").write_text(json.dumps(ev))
    (tmp_path / "authors/experts/cartpole").mkdir(parents=True)
    lines = diagnose(tmp_path, cartpole, "gail", 1).splitlines()
    ours = [x for x in lines if x.startswith("- ours against the authors' own 7 runs")]
    assert len(ours) == 1 and ours[0].endswith(": no evidence of a difference")
    theirs = next(x for x in lines if x.startswith("- on the authors' experts: 175.86 over 7"))
    assert "; its runs against the authors' own 7 runs of the cell" in theirs
    # a task the raw results do not cover gets no such line
    assert not any(
        "authors' own" in x
        for x in diagnose(_results(tmp_path / "h"), HOPPER, "gail", 4).splitlines()
    )


def test_diagnose_shows_a_run_in_flight_how_far_it_has_come(tmp_path):
    # seed-3 of the Hopper cell has no eval.json: in flight, 50 of its iterations written
    results = _results(tmp_path)
    run = results / "runs/hopper/gail/trajs-4/seed-3"
    it = np.arange(50)
    pd.DataFrame({"iter": it, "return_mean": 2.0 * it, "entropy": 3.0 - it / 50,
                  "budget_eval_mean": np.where(it % 25 == 24, 7.0 * it, np.nan)}).to_csv(
        run / "progress.csv", index=False)  # fmt: skip
    budget = registry_config(HOPPER, "gail", 0.0)["trpo"]["iterations"]
    lines = diagnose(results, HOPPER, "gail", 4).splitlines()
    at = lines.index(f"- seed-3: not finished (50 of {budget} iterations)")
    assert lines[at + 1] == "  - budget curve (10 deterministic episodes): it24=168.0, it49=343.0"
    assert lines[at + 2].startswith("  - batch return: it4=8.0, ")
    assert lines[at + 3] == "  - policy entropy: 3.00 -> 2.02"
    # its numbers are not the cell's: the two finished current runs still make it
    assert "over 2 runs" in lines[2]
    # with its timing, how long it still needs at its latest pace
    pd.DataFrame({"iter": it, "sample_s": 3.0, "update_s": 1.0, "steps_per_s": 0.0}).to_csv(
        run / "timing.csv", index=False)  # fmt: skip
    assert budget == 501  # 451 iterations left at 4 s each: 1,804 s
    assert ("- seed-3: not finished (50 of 501 iterations; 30 min left at its latest pace)"
            in diagnose(results, HOPPER, "gail", 4).splitlines())  # fmt: skip
