"""run-all: the paper grid, resuming after SIGKILL, failures, concurrent sweeps, Ray."""

import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from typer.testing import CliRunner

from imitate.cli.app import app
from imitate.registry.tasks import ALGOS, UnknownTaskError
from imitate.store.runs import ImitateError
from imitate.sweep import run_all as sweep

CMD = [sys.executable, "-m", "imitate", "run-all", "--preset", "smoke"]


def test_paper_grid_has_exactly_the_appendix_cells():
    classic = sweep.grid(sweep.resolve_tasks("classic"), list(ALGOS), "paper")
    assert len(classic) == 336  # 3 tasks x 4 algorithms x 4 sizes x 7 runs
    assert Counter(j.trajectories for j in classic) == {1: 84, 4: 84, 7: 84, 10: 84}
    reacher = sweep.grid(["reacher"], list(ALGOS), "paper")
    assert len(reacher) == 84  # (BC + GAIL at 3 lambdas) x 3 sizes x 7 runs
    assert {(j.algo, j.causal_entropy) for j in reacher} == {
        ("bc", 0.0), ("gail", 0.0), ("gail", 0.001), ("gail", 0.01)}  # fmt: skip
    loco = sweep.grid(["halfcheetah", "hopper", "walker", "ant"], list(ALGOS), "paper")
    assert len(loco) == 4 * 4 * 4 * 5
    assert len(sweep.grid(["humanoid"], list(ALGOS), "paper")) == 4 * 3
    # Table 2 budgets: the paper grid uses the task defaults (301 x 5000 for classic control).
    assert {j.budget() for j in classic if j.algo != "bc"} == {(301, 5000)}
    assert sweep.resolve_tasks("all") == sweep.resolve_tasks("classic,reacher,mujoco")


def test_bad_grid_options():
    with pytest.raises(ImitateError, match="unknown preset"):
        sweep.grid(["cartpole"], ["gail"], "huge")
    with pytest.raises(ImitateError, match="unknown algorithm"):
        sweep.grid(["cartpole"], ["dagger"], "paper")
    with pytest.raises(UnknownTaskError, match="unknown task"):
        sweep.resolve_tasks("cartpole,pong")
    with pytest.raises(ImitateError, match="--seeds must be positive"):
        sweep.grid(["cartpole"], ["gail"], "paper", seeds=0)
    with pytest.raises(ImitateError, match="unknown backend 'mujoco'"):
        sweep.grid(["cartpole"], ["gail"], "paper", backend="mujoco")


def _evals(results: Path) -> dict[str, str]:
    """Every eval.json, whole (they hold no wall times, so equal runs give equal files)."""
    return {str(p.relative_to(results)): p.read_text() for p in sorted(results.rglob("eval.json"))}


def _setup(tmp: Path, cartpole_results: Path) -> Path:
    # Share the committed CartPole expert and dataset, so the sweep only runs the grid.
    tmp.mkdir()
    for sub in ("data", "experts"):
        (tmp / sub).symlink_to(cartpole_results / sub)
    (cartpole_results / "experts/cartpole/eval.json").write_text('{"returns": [200.0]}')
    return tmp


@pytest.mark.slow
def test_sigkill_mid_sweep_then_rerun_matches_uninterrupted(tmp_path, cartpole_results):
    ref = _setup(tmp_path / "ref", cartpole_results)
    subprocess.run([*CMD, "--results", str(ref), "--jobs", "2"], check=True, capture_output=True)
    out = _setup(tmp_path / "killed", cartpole_results)
    proc = subprocess.Popen([*CMD, "--results", str(out), "--jobs", "2"], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(out.rglob("runs-smoke/**/eval.json"))) < 3:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers, mid-way
    proc.wait()
    assert 3 <= len(list(out.rglob("runs-smoke/**/eval.json"))) < 8
    subprocess.run([*CMD, "--results", str(out), "--jobs", "2"], check=True, capture_output=True)
    assert _evals(out) == _evals(ref) and len(_evals(ref)) == 8  # rglob skips the linked expert
    assert not list(out.rglob("*.tmp"))


def test_failed_run_does_not_stop_the_sweep_and_is_retried(tmp_path, cartpole_results, monkeypatch):
    results = _setup(tmp_path / "r", cartpole_results)
    import imitate.stages.imitation

    real_run = imitate.stages.imitation.run

    def flaky(task, algo, *args, **kwargs):
        if algo == "fem":
            raise RuntimeError("simulated crash in fem")
        return real_run(task, algo, *args, **kwargs)

    monkeypatch.setattr(imitate.stages.imitation, "run", flaky)
    lines: list[str] = []
    counts = sweep.sweep(["cartpole"], list(ALGOS), "smoke", results,
                         sweep.local_executor(1), report=lines.append)  # fmt: skip
    assert counts["failed"] == 2 and counts["done"] == 6
    failed = results / "runs-smoke/cartpole/fem/trajs-1/seed-0/failed.json"
    assert "simulated crash in fem" in json.loads(failed.read_text())["error"]
    assert any("FAILED: simulated crash in fem" in line for line in lines)
    monkeypatch.setattr(imitate.stages.imitation, "run", real_run)
    counts = sweep.sweep(["cartpole"], list(ALGOS), "smoke", results,
                         sweep.local_executor(1), report=lines.append)  # fmt: skip
    assert counts == {"done": 2, "failed": 0, "locked": 0, "skipped": 6, "deferred": 0,
                      "stopped": 0}  # fmt: skip
    assert not failed.exists()
    records = [json.loads(p.read_text()) for p in sorted((results / "runs-smoke/sweeps").iterdir())]
    assert [r["status"] for r in records] == ["finished", "finished"]
    assert [r["counts"]["failed"] for r in records] == [2, 0]
    assert records[1]["counts"]["done"] == 2 and records[1]["options"]["preset"] == "smoke"
    assert {"started", "updated", "wall_s", "git_revision", "host"} <= set(records[0])


def test_an_interrupted_sweep_leaves_its_record(tmp_path, cartpole_results):
    results = _setup(tmp_path / "r", cartpole_results)

    def executor(jobs, results, force, done, deadline=None):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep.sweep(["cartpole"], ["gail"], "smoke", results, executor, report=lambda _: None)
    (record,) = (results / "runs-smoke/sweeps").iterdir()
    assert json.loads(record.read_text())["status"] == "interrupted"


@pytest.mark.slow
def test_two_concurrent_sweeps_never_duplicate_a_run(tmp_path, cartpole_results):
    results = _setup(tmp_path / "r", cartpole_results)
    procs = [subprocess.Popen([*CMD, "--results", str(results), "--jobs", "1"],
                              stdout=subprocess.PIPE, text=True) for _ in range(2)]  # fmt: skip
    outputs = [p.communicate(timeout=300)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), outputs
    ran = [line.split(": ")[0].split("] ")[1] for out in outputs for line in out.splitlines()
           if line.startswith("[") and "+/-" in line]  # fmt: skip
    assert len(ran) == len(set(ran)) == 8, outputs  # each run ran in exactly one sweep
    assert len(_evals(results)) == 8


def test_dry_run_counts(tmp_path, cartpole_results):
    results = _setup(tmp_path / "r", cartpole_results)
    rows = sweep.dry_run(sweep.grid(["cartpole"], ["gail", "bc"], "smoke"), results, "smoke")
    assert {r["algo"]: (r["done"], r["pending"], r["env_steps_left"]) for r in rows} == {
        "gail": (0, 2, 2 * 2 * 500), "bc": (0, 2, 0)}  # fmt: skip
    # nothing measured yet (no finished run, no expert timing): no estimate
    assert {r["algo"]: (r["core_h_left"], r["unestimated"]) for r in rows} == {
        "gail": (0.0, 2), "bc": (0.0, 2)}  # fmt: skip


def test_dry_run_estimates_core_hours_and_counts_only_what_a_resume_still_does(
    cartpole_results,
):
    from imitate.cli.runs import _core_hours
    from imitate.stages.demos import file_sha256

    digest = file_sha256(cartpole_results / "data/cartpole/demos.npz")
    first, second = sweep.grid(["cartpole"], ["gail"], "smoke")  # k = 1 and 4, 2 x 500 pairs
    cfg = {"task": "cartpole", "algo": "gail", "trajectories": first.trajectories, "seed": 0,
           "causal_entropy": 0.0, "algo_version": 2, "trpo": {"iterations": 2, "batch_size": 500},
           "dataset": {"sha256": digest}}  # fmt: skip
    done = first.out_dir(cartpole_results)
    _write(done / "config.json", cfg)
    _write(done / "eval.json", {"mean": 1.0})
    _write(done / "wall.json", {"train_s": 7200.0})  # a finished run took 2 h on this machine
    (row,) = [r for r in sweep.dry_run([first, second], cartpole_results, "smoke")
              if r["algo"] == "gail"]  # fmt: skip
    assert (row["done"], row["pending"], row["env_steps_left"]) == (1, 1, 1000)
    assert (row["core_h_left"], row["unestimated"]) == (2.0, 0)
    # the second run stopped after 1 of its 2 iterations: half its steps and time are left
    flight = second.out_dir(cartpole_results)
    flight.mkdir(parents=True)
    (flight / "checkpoint.pt").write_bytes(b"ckpt")
    (flight / "progress.csv").write_text("iter,env_steps\n0,500\n")
    (row,) = [r for r in sweep.dry_run([first, second], cartpole_results, "smoke")
              if r["algo"] == "gail"]  # fmt: skip
    assert (row["env_steps_left"], row["core_h_left"]) == (500, 1.0)
    # once its iteration is timed, the run in flight goes on at its own pace (the machine that
    # ran it), not at the finished run's: 1 iteration left at 90 s
    (flight / "timing.csv").write_text("iter,sample_s,update_s,steps_per_s\n0,80.0,10.0,5.6\n")
    assert sweep.estimate_seconds(second, cartpole_results) == 90.0
    (row,) = [r for r in sweep.dry_run([first, second], cartpole_results, "smoke")
              if r["algo"] == "gail"]  # fmt: skip
    assert row["core_h_left"] == 90.0 / 3600
    # a stale run starts over: it goes by the finished run, not by its old timing
    assert sweep.estimate_seconds(second, cartpole_results, resume=False) == 7200.0
    # an unreadable or non-finite timing is no measurement: back to the finished run's share
    for bad in ["garbage", "iter,sample_s,update_s\n0,nan,1\n", "iter,sample_s\n0,1\n"]:
        (flight / "timing.csv").write_text(bad)
        assert sweep.estimate_seconds(second, cartpole_results) == 3600.0
    (flight / "timing.csv").unlink()
    out = CliRunner().invoke(app, ["run-all", "--tasks", "cartpole", "--algos", "gail",
                                   "--preset", "smoke", "--seeds", "1", "--dry-run",
                                   "--results", str(cartpole_results)])  # fmt: skip
    assert out.exit_code == 0, out.output
    # the smoke expert (untrained here, no timing.csv) has no estimate: the total says so
    assert "pace measured here: 1.0+ (1 job with nothing measured to go by)" in out.output
    # and the wall time it needs on this machine kind, two runs side by side
    two = CliRunner().invoke(app, ["run-all", "--tasks", "cartpole", "--algos", "gail",
                                   "--preset", "smoke", "--seeds", "1", "--dry-run", "--jobs",
                                   "2", "--results", str(cartpole_results)])  # fmt: skip
    assert "at 2 runs side by side on this machine: about 0.5 hours of wall time" in two.output
    # as printed: "+" where some jobs had nothing measured, "?" where none had, "-" when done
    assert [_core_hours(*a) for a in [(1.04, 0), (1.0, 3), (0.0, 2), (0.0, 0)]] == [
        "1.0", "1.0+", "?", "-"]  # fmt: skip


def _timed(out: Path, cfg: dict, rates: list[float]) -> None:
    """A run (or expert) directory: ``cfg`` as its config.json, one timing row per rate."""
    _write(out / "config.json", cfg)
    rows = "".join(f"{i},1.0,1.0,{r}\n" for i, r in enumerate(rates))
    (out / "timing.csv").write_text("iter,sample_s,update_s,steps_per_s\n" + rows)


def test_estimates_go_by_what_this_machines_cpu_measured_first(cartpole_results, monkeypatch):
    # GIVEN a finished GAIL run of another machine (2 h, at 9,000 steps/s) and this machine's
    # CPU model "CPU A", WHEN iterations of the task were timed on a CPU A, THEN a pending run
    # is estimated at CPU A's rate: the same algorithm's first, then the task's other TRPO
    # runs', then its expert's less the cost learner's 15%; other machines' only without them.
    from imitate.registry.tasks import ALGO_VERSIONS
    from imitate.stages.demos import file_sha256
    from imitate.sweep import state as jobstate

    monkeypatch.setattr(jobstate, "cpu_model", lambda: "CPU A")
    first, second = (j for j in sweep.grid(["cartpole"], ["gail"], "paper")
                     if j.trajectories in (1, 4) and j.seed == 0)  # fmt: skip
    steps = second.env_steps  # 301 x 5000
    on = {"B": {"versions": {"cpu": "CPU B"}}, "A": {"versions": {"cpu": "CPU A"}}}
    digest = file_sha256(cartpole_results / "data/cartpole/demos.npz")
    gail = {"task": "cartpole", "algo": "gail", "trajectories": 1, "seed": 0,
            "causal_entropy": 0.0, "algo_version": ALGO_VERSIONS["gail"],
            "dataset": {"sha256": digest},
            "trpo": {"iterations": 301, "batch_size": 5000}}  # fmt: skip
    finished = first.out_dir(cartpole_results)
    _timed(finished, {**gail, **on["B"]}, [9000.0] * 3)
    _write(finished / "wall.json", {"train_s": 7200.0})
    assert jobstate.rate_here(second, cartpole_results) is None  # nothing timed on a CPU A
    assert sweep.estimate_seconds(second, cartpole_results) == 7200.0
    # an expert timed here: its median rate, less 15%
    expert = cartpole_results / "experts/cartpole"
    _timed(expert, on["A"], [1150.0, 2300.0, 3450.0])
    assert jobstate.rate_here(second, cartpole_results) == pytest.approx(2000.0)
    assert sweep.estimate_seconds(second, cartpole_results) == pytest.approx(steps / 2000.0)
    # another TRPO algorithm's run timed here comes before the expert; BC measures no rate
    fem = cartpole_results / "runs/cartpole/fem/trajs-1/seed-0"
    _timed(fem, on["A"], [1000.0, 3000.0, 4000.0])
    _timed(cartpole_results / "runs/cartpole/bc/trajs-1/seed-0", on["A"], [1.0] * 5)
    assert jobstate.rate_here(second, cartpole_results) == 3000.0
    # the same algorithm's iterations timed here come first: a run resumed on a CPU A at
    # iteration 2 counts only from there (its ``trained_by``)
    _timed(finished, {**gail, "trained_by": [
        {"from_iteration": 0, **on["B"]}, {"from_iteration": 2, **on["A"]}]},
        [9000.0, 9000.0, 500.0, 700.0, 500.0])  # fmt: skip
    assert jobstate.rate_here(second, cartpole_results) == 500.0
    assert sweep.estimate_seconds(second, cartpole_results) == pytest.approx(steps / 500.0)
    # a run in flight still goes by its own latest iterations
    flight = second.out_dir(cartpole_results)
    _timed(flight, on["A"], [100.0])
    (flight / "checkpoint.pt").write_bytes(b"ckpt")
    (flight / "progress.csv").write_text("iter,env_steps\n0,5000\n")
    assert sweep.estimate_seconds(second, cartpole_results) == pytest.approx(2.0 * 300)
    # BC has no rate; a machine whose CPU has no name falls back to the finished runs
    bc = next(iter(sweep.grid(["cartpole"], ["bc"], "paper")))
    assert jobstate.rate_here(bc, cartpole_results) is None
    monkeypatch.setattr(jobstate, "cpu_model", lambda: None)
    assert jobstate.rate_here(first, cartpole_results) is None


def test_unreadable_timings_measure_no_rate(tmp_path):
    from imitate.store import timings

    out = tmp_path / "run"
    for cfg, timing in [
        ("not json", "iter,sample_s,update_s,steps_per_s\n0,1,1,100\n"),
        (json.dumps({"versions": {"cpu": "X"}}), "garbage"),
        (json.dumps({"versions": {"cpu": "X"}}), "iter,steps_per_s\n0,nan\n1,-5\n2,0\n"),
        (json.dumps({"trained_by": [{"from_iteration": 3, "versions": {"cpu": "X"}}]}),
         "iter,steps_per_s\n0,100\n1,100\n"),  # before its first segment: not attributed
        (json.dumps({"versions": "X"}), "iter,steps_per_s\n0,100\n"),
        (json.dumps({"trained_by": [{"from_iteration": 2, "versions": {"cpu": "X"}},
                                    {"from_iteration": 0, "versions": {"cpu": "Y"}}]}),
         "iter,steps_per_s\n0,100\n3,100\n"),  # segments out of order: not ours
    ]:  # fmt: skip
        out.mkdir(exist_ok=True)
        (out / "config.json").write_text(cfg)
        (out / "timing.csv").write_text(timing)
        assert timings.rates_on(out, "X") == []
    (out / "timing.csv").write_bytes(b"iter,steps_per_s\n0,\xff\n")
    assert timings.rates_on(out, "X") == []
    assert timings.rates_on(tmp_path / "missing", "X") == []


def test_rates_are_reread_when_a_file_changes_however_fast(tmp_path):
    # GIVEN a run's timings read once, WHEN timing.csv is rewritten at once with rows of the
    # same length, or config.json moves the run to another CPU, THEN the next read sees it
    # (each file's contents key the parse, not its time or size, which may not change).
    from imitate.store import timings

    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text(json.dumps({"versions": {"cpu": "X"}}))
    (out / "timing.csv").write_text("iter,steps_per_s\n0,100\n1,300\n")
    assert timings.rates_on(out, "X") == [100.0, 300.0]
    (out / "timing.csv").write_text("iter,steps_per_s\n0,200\n1,400\n")
    assert timings.rates_on(out, "X") == [200.0, 400.0]
    assert timings.rates_on(out, "Y") == []
    (out / "config.json").write_text(json.dumps({"versions": {"cpu": "Y"}}))
    assert timings.rates_on(out, "X") == []
    assert timings.rates_on(out, "Y") == [200.0, 400.0]
    # a resumed run's segments: iteration 1 onwards ran on X
    trained_by = [{"from_iteration": 0, "versions": {"cpu": "Y"}},
                  {"from_iteration": 1, "versions": {"cpu": "X"}}]  # fmt: skip
    (out / "config.json").write_text(json.dumps({"trained_by": trained_by}))
    assert timings.rates_on(out, "X") == [400.0]
    assert timings.rates_on(out, "Y") == [200.0]


@pytest.mark.slow
def test_ray_executor_matches_local(tmp_path, cartpole_results):
    ray = pytest.importorskip("ray")
    local = _setup(tmp_path / "local", cartpole_results)
    remote = _setup(tmp_path / "ray", cartpole_results)
    sweep.sweep(["cartpole"], ["gail"], "smoke", local, sweep.local_executor(1),
                report=lambda s: None)  # fmt: skip
    try:
        counts = sweep.sweep(["cartpole"], ["gail"], "smoke", remote,
                             sweep.ray_executor(None), report=lambda s: None)  # fmt: skip
    finally:
        ray.shutdown()
    assert counts["done"] == 2
    assert _evals(remote) == _evals(local)
    for p in local.rglob("runs-smoke/**/progress.csv"):
        assert (remote / p.relative_to(local)).read_text() == p.read_text()
        assert (remote / p.relative_to(local)).with_name("policy.pt").exists()


@pytest.mark.slow
def test_sigterm_stops_a_sweep_like_ctrl_c_and_the_rerun_completes(tmp_path, cartpole_results):
    out = _setup(tmp_path / "r", cartpole_results)
    cmd = [*CMD, "--results", str(out), "--jobs", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(out.rglob("runs-smoke/**/eval.json"))) < 2:
        time.sleep(0.02)
    proc.terminate()
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err, err
    (record,) = (out / "runs-smoke/sweeps").iterdir()
    assert json.loads(record.read_text())["status"] == "interrupted"
    subprocess.run(cmd, check=True, capture_output=True)
    assert len(_evals(out)) == 8 and not list(out.rglob("*.tmp"))


def _write(path: Path, obj: object) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj))


def test_an_expert_behind_the_registry_budget_is_pending_and_keeps_its_seed(tmp_path):
    job = sweep.expert_job("mountaincar", "paper")
    out = job.out_dir(tmp_path)
    _write(out / "eval.json", {"returns": [-100.0]})
    (out / "policy.pt").write_bytes(b"w")
    assert sweep.status(job, tmp_path) == "done"  # no config.json: an expert from elsewhere
    _write(out / "config.json", {"seed": 4, "trpo": {"iterations": 51}})
    assert sweep.status(job, tmp_path) == "pending"  # the registry asks for 101: resume it
    _write(out / "config.json", {"seed": 4, "trpo": {"iterations": 101}})
    assert sweep.status(job, tmp_path) == "done"
    assert sweep.recorded_seed(out, 0) == 4 and sweep.recorded_seed(tmp_path / "none", 0) == 0
    _write(out / "config.json", {"seed": 4, "trpo": {"iterations": 51}})
    (out / "progress.csv").write_text("iter,env_steps\n0,5000\n1,255000\n")
    jobs = sweep.grid(["mountaincar"], ["bc"], "paper")
    (row,) = [r for r in sweep.dry_run(jobs, tmp_path, "paper") if r["algo"] == "expert"]
    assert row["env_steps_left"] == 101 * 5000 - 255000  # only what the resume still has to do


def test_runs_on_a_resampled_dataset_are_not_done(tmp_path, cartpole_results):
    from imitate.stages.demos import file_sha256

    job = sweep.Job("run", "cartpole", "gail", 1, 0, 0.0, 2, 500, "runs-smoke")
    out = job.out_dir(cartpole_results)
    digest = file_sha256(cartpole_results / "data/cartpole/demos.npz")
    config = {"task": "cartpole", "algo": "gail", "trajectories": 1, "seed": 0,
              "causal_entropy": 0.0, "algo_version": 2,
              "trpo": {"iterations": 2, "batch_size": 500},
              "dataset": {"sha256": digest}}  # fmt: skip
    _write(out / "config.json", config)
    _write(out / "eval.json", {"mean": 1.0})
    assert sweep.status(job, cartpole_results) == "done"
    assert sweep.staleness(out / "config.json", job, cartpole_results) is None
    _write(out / "config.json", {**config, "dataset": {"sha256": "0" * 64}})
    assert sweep.status(job, cartpole_results) == "stale"
    assert sweep.staleness(out / "config.json", job, cartpole_results) == "dataset resampled"


def test_runs_of_an_older_algorithm_version_are_stale_and_dry_run_says_why(cartpole_results):
    from imitate.stages.demos import file_sha256

    digest = file_sha256(cartpole_results / "data/cartpole/demos.npz")
    jobs = [j for j in sweep.grid(["cartpole"], ["gail", "bc"], "smoke") if j.trajectories == 1]
    for job, version in zip(jobs, (1, None), strict=True):  # GAIL v1; BC from before versions
        budget = ({"bc": {"steps": job.budget()[0]}} if job.algo == "bc" else
                  {"trpo": {"iterations": 2, "batch_size": 500}})  # fmt: skip
        config = {"task": "cartpole", "algo": job.algo, "trajectories": 1, "seed": 0,
                  "causal_entropy": 0.0, "dataset": {"sha256": digest}, **budget}  # fmt: skip
        if version is not None:
            config["algo_version"] = version
        _write(job.out_dir(cartpole_results) / "config.json", config)
        _write(job.out_dir(cartpole_results) / "eval.json", {"mean": 1.0})
        assert sweep.status(job, cartpole_results) == "stale"
        why = sweep.staleness(job.out_dir(cartpole_results) / "config.json", job, cartpole_results)
        assert why == "older algorithm"
    rows = {r["algo"]: r for r in sweep.dry_run(
        sweep.grid(["cartpole"], ["gail", "bc"], "smoke"), cartpole_results, "smoke")}  # fmt: skip
    assert rows["gail"]["stale"] == 1 and rows["gail"]["pending"] == 1
    assert rows["gail"]["why_stale"] == "older algorithm x1"
    assert rows["gail"]["env_steps_left"] == 2 * 2 * 500  # both sizes still to run
    result = CliRunner().invoke(app, ["run-all", "--tasks", "cartpole", "--algos", "gail,bc",
                                      "--preset", "smoke", "--dry-run", "--results",
                                      str(cartpole_results)])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "0 done, 2 stale (rerun), 3 pending, 0 failed" in result.output  # +1: the expert


def test_a_dataset_of_an_older_sampling_rule_is_resampled(cartpole_results):
    from imitate.stages.demos import file_sha256

    data = cartpole_results / "data/cartpole"
    expert = file_sha256(cartpole_results / "experts/cartpole/policy.pt")
    # GIVEN a dataset whose meta.json names the current expert but no sampling rule (version 1)
    _write(data / "meta.json", {"expert_sha256": expert, "seed": 0, "trajectories": 3})
    before = (data / "demos.npz").read_bytes()
    sweep.ensure_dataset("cartpole", cartpole_results)
    # THEN it is resampled by the paper's pool: 3 + 7 - 1 stored
    meta = json.loads((data / "meta.json").read_text())
    assert meta["sampling"]["version"] == 2 and meta["stored"] == 9
    assert (data / "demos.npz").read_bytes() != before


def test_a_dataset_from_an_earlier_expert_is_resampled(tmp_path, cartpole_results):
    from imitate.stages.demos import file_sha256

    data = cartpole_results / "data/cartpole"
    before = (data / "demos.npz").read_bytes()
    sweep.ensure_dataset("cartpole", cartpole_results)  # no meta.json: brought from elsewhere
    assert (data / "demos.npz").read_bytes() == before and not (data / "meta.json").exists()
    _write(data / "meta.json", {"expert_sha256": "0" * 64, "seed": 0, "trajectories": 3})
    sweep.ensure_dataset("cartpole", cartpole_results)
    meta = json.loads((data / "meta.json").read_text())
    expert = cartpole_results / "experts/cartpole/policy.pt"
    assert meta["expert_sha256"] == file_sha256(expert) and meta["trajectories"] == 3
    assert (data / "demos.npz").read_bytes() != before
    again = (data / "demos.npz").stat().st_mtime_ns
    sweep.ensure_dataset("cartpole", cartpole_results)  # now current: left alone
    assert (data / "demos.npz").stat().st_mtime_ns == again


def test_interleave_puts_every_tasks_end_sizes_first():
    tasks = ["halfcheetah", "hopper", "walker", "ant"]
    jobs = sweep.interleave(sweep.grid(tasks, ["gail"], "paper", seeds=1))
    assert [(j.task, j.trajectories) for j in jobs[:8]] == [
        (t, k) for k in (4, 25) for t in tasks]  # fmt: skip
    assert [j.trajectories for j in jobs[8:]] == [11] * 4 + [18] * 4
    assert sorted(jobs, key=lambda j: j.label) == sorted(
        sweep.grid(tasks, ["gail"], "paper", seeds=1), key=lambda j: j.label
    )  # the same jobs


def test_sizes_keeps_only_those_dataset_sizes_in_grid_order():
    tasks = ["halfcheetah", "hopper", "humanoid"]
    full = sweep.grid(tasks, ["gail", "fem"], "paper", seeds=1)
    some = sweep.grid(tasks, ["gail", "fem"], "paper", seeds=1, sizes=[25, 4])
    assert some == [j for j in full if j.trajectories in (4, 25)]  # the same jobs, same order
    assert {(j.task, j.trajectories) for j in some} == {
        (t, k) for t in ("halfcheetah", "hopper") for k in (4, 25)}  # fmt: skip
    # seeds 1-4 at the end sizes only
    assert len(sweep.grid(["hopper"], ["gail"], "paper", sizes=[4, 25])) == 2 * 5
    with pytest.raises(ImitateError, match=r"--sizes 7: .*hopper: 4, 11, 18, 25"):
        sweep.grid(["hopper"], ["gail"], "paper", sizes=[4, 7])
    # quick runs the end sizes only, so 11 is not one of its sizes
    with pytest.raises(ImitateError, match="--sizes 11: .*in preset quick"):
        sweep.grid(["hopper"], ["gail"], "quick", sizes=[11])


def test_run_all_sizes_on_the_command_line(tmp_path, cartpole_results):
    out = CliRunner().invoke(app, ["run-all", "--tasks", "cartpole", "--algos", "gail",
                                   "--preset", "paper", "--sizes", "1,10", "--dry-run",
                                   "--results", str(cartpole_results)])  # fmt: skip
    assert out.exit_code == 0, out.output
    (row,) = [r for r in map(str.split, out.output.splitlines()) if r[:2] == ["cartpole", "gail"]]
    assert sum(map(int, row[2:6])) == 14  # done + stale + pending + failed: 2 sizes x 7 runs
    for bad, says in [("4,x", "'x' is not a number"), ("0", "--sizes must be positive"),
                      (",", "names no dataset size"),
                      ("5", "--sizes 5: no selected task")]:  # fmt: skip
        res = CliRunner().invoke(app, ["run-all", "--tasks", "cartpole", "--sizes", bad,
                                       "--dry-run", "--results", str(tmp_path)])  # fmt: skip
        assert res.exit_code == 1 and says in res.output and "Traceback" not in res.output


def test_runs_on_a_dataset_the_sweep_resamples_rerun_in_that_same_sweep(cartpole_results):
    from imitate.stages.demos import SAMPLING_VERSION, file_sha256

    results = cartpole_results
    (results / "experts/cartpole/eval.json").write_text('{"returns": [200.0]}')
    lines: list[str] = []

    def run_all() -> dict[str, int]:
        return sweep.sweep(["cartpole"], ["bc"], "smoke", results, sweep.local_executor(1),
                           report=lines.append)  # fmt: skip

    assert run_all()["done"] == 2
    # GIVEN a dataset sampled from an earlier expert (the expert trained on since, e.g. a
    # raised registry budget): the next sweep resamples it before the grid...
    _write(results / "data/cartpole/meta.json",
           {"expert_sha256": "0" * 64, "seed": 0, "trajectories": 10,
            "sampling": {"version": SAMPLING_VERSION}})  # fmt: skip
    jobs = sweep.grid(["cartpole"], ["bc"], "smoke")
    (row,) = [r for r in sweep.dry_run(jobs, results, "smoke") if r["algo"] == "bc"]
    assert (row["done"], row["stale"]) == (0, 2)  # the dry run already counts them
    assert row["why_stale"] == "dataset resampled first (earlier expert) x2"
    counts = run_all()
    # ...and THEN reruns the two BC runs made on the old one, in the same sweep
    assert counts["done"] == 2 and counts["skipped"] == 0, lines
    assert "2 finished runs are stale on a resampled dataset and rerun" in lines
    digest = file_sha256(results / "data/cartpole/demos.npz")
    for job in sweep.grid(["cartpole"], ["bc"], "smoke"):
        assert sweep.status(job, results) == "done"
        config = json.loads((job.out_dir(results) / "config.json").read_text())
        assert config["dataset"]["sha256"] == digest
    assert run_all() == {"done": 0, "failed": 0, "locked": 0, "skipped": 2, "deferred": 0,
                         "stopped": 0}  # fmt: skip
    # an expert that trains on (a raised budget) will change: its dataset, and the runs, redo
    (results / "experts/cartpole/eval.json").unlink()
    (row,) = [r for r in sweep.dry_run(jobs, results, "smoke") if r["algo"] == "bc"]
    assert row["why_stale"] == "dataset resampled first (expert still training) x2"
    # a dataset brought from elsewhere (no expert hash in meta.json) is kept, and so are its runs
    (results / "data/cartpole/meta.json").unlink()
    (row,) = [r for r in sweep.dry_run(jobs, results, "smoke") if r["algo"] == "bc"]
    assert (row["done"], row["stale"]) == (2, 0)


def test_dataset_staleness_names_the_first_reason_and_keeps_brought_datasets(cartpole_results):
    from imitate.stages.demos import SAMPLING_VERSION, file_sha256

    results, d = cartpole_results, cartpole_results / "data/cartpole"
    expert = file_sha256(results / "experts/cartpole/policy.pt")

    def meta(sha: str, version: int = SAMPLING_VERSION) -> None:
        _write(d / "meta.json", {"expert_sha256": sha, "sampling": {"version": version}})

    meta(expert)
    assert sweep.dataset_staleness("cartpole", results) is None
    assert sweep.dataset_staleness("cartpole", results, expert_pending=True) == (
        "expert still training")  # fmt: skip
    meta("0" * 64)
    assert sweep.dataset_staleness("cartpole", results, expert_pending=True) == "earlier expert"
    meta(expert, SAMPLING_VERSION - 1)
    assert sweep.dataset_staleness("cartpole", results) == "older sampling rule"
    (d / "meta.json").unlink()  # brought from elsewhere: kept, whatever the expert does
    assert sweep.dataset_staleness("cartpole", results, expert_pending=True) is None
    (d / "demos.npz").unlink()
    assert sweep.dataset_staleness("cartpole", results, expert_pending=True) == "no dataset"


def test_no_report_leaves_the_report_to_one_later_command(tmp_path, cartpole_results):
    # Two run-all processes sharing a results directory would both write its report, and one
    # killed at --until leaves it half written; --no-report skips it, `imitate report` after.
    res = _setup(tmp_path / "res", cartpole_results)
    args = ["run-all", "--tasks", "cartpole", "--algos", "bc", "--preset", "smoke",
            "--jobs", "1", "--results", str(res)]  # fmt: skip
    out = CliRunner().invoke(app, [*args, "--no-report"])
    assert out.exit_code == 0, out.output
    assert len(list(res.glob("runs-smoke/cartpole/bc/*/*/eval.json"))) == 2
    assert not (res / "report-smoke").exists()
    hint = f"imitate report --results {res} --runs runs-smoke --out {res / 'report-smoke'}"
    assert hint in out.output
    again = CliRunner().invoke(app, ["report", *hint.split()[2:]])
    assert again.exit_code == 0, again.output
    assert "cartpole,1,bc,0.0,1," in (res / "report-smoke/table3.csv").read_text()
    out = CliRunner().invoke(app, args)  # the default still writes it, here all runs done
    assert out.exit_code == 0 and "already done" in out.output
    assert (res / "report-smoke/README.md").is_file()


@pytest.mark.mujoco
def test_a_sweep_on_paper_recipe_experts_trains_them_the_authors_way(tmp_path):
    # GIVEN --experts paper-recipe with no expert yet, WHEN the sweep's expert job runs, THEN it
    # trains with the recipe (1x50 leaky ReLU, 2000-step episodes) and counts as done after
    from imitate.sweep.executors import execute
    from imitate.sweep.state import status

    job = sweep.expert_job("halfcheetah", "smoke", recipe="paper")
    assert job.recipe == "paper" and sweep.expert_job("halfcheetah", "paper", recipe="paper"
                                                      ).iterations == 501  # fmt: skip
    tree = tmp_path / "paper-recipe"
    assert status(job, tree) == "pending"
    got = execute(job, tree)
    assert got["status"] == "done", got
    trpo = json.loads((tree / "experts/halfcheetah/config.json").read_text())["trpo"]
    assert (trpo["hidden"], trpo["nonlin"], trpo["max_traj_len"]) == ([50], "lrelu", 2000)
    assert status(job, tree) == "done"
