"""The run-file layer (``imitate.store.runs``) and config validation, tested directly."""

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from imitate.registry import config
from imitate.store import identity, runs
from imitate.store.runs import cached_digest, file_sha256


def test_atomic_write_leaves_the_old_file_when_the_writer_dies(tmp_path, monkeypatch):
    path = tmp_path / "eval.json"
    runs.write_json(path, {"mean": 1.0})

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        runs.write_json(path, {"mean": 2.0})
    assert json.loads(path.read_text()) == {"mean": 1.0}
    assert not list(tmp_path.glob(".*.tmp"))  # the temp file is cleaned up


def test_run_lock_excludes_a_second_process_and_dies_with_its_holder(tmp_path):
    code = (
        "import sys, time; from pathlib import Path; from imitate.store.runs import run_lock\n"
        "with run_lock(Path(sys.argv[1])):\n    print('locked', flush=True); time.sleep(30)"
    )
    holder = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE,
                              text=True)  # fmt: skip
    assert holder.stdout.readline().strip() == "locked"
    with pytest.raises(runs.RunLocked, match="being worked on by another process"):
        with runs.run_lock(tmp_path):
            pass
    holder.kill()
    holder.wait()
    (tmp_path / ".eval.json.abc.tmp").write_text("half")  # a dead writer's temp file
    with runs.run_lock(tmp_path):  # the kernel dropped the dead process's lock
        assert not (tmp_path / ".eval.json.abc.tmp").exists()


def test_is_done_needs_eval_and_the_same_experiment(tmp_path):
    cfg = {"task": "cartpole", "algo": "gail", "trajectories": 1, "seed": 0, "causal_entropy": 0,
           "trpo": {"iterations": 5}}  # fmt: skip
    runs.write_json(tmp_path / "config.json", {**cfg, "git_revision": "abc", "versions": {}})
    assert not identity.is_done(tmp_path, cfg)  # no eval.json yet
    runs.write_json(tmp_path / "eval.json", {"mean": 1.0})
    assert identity.is_done(tmp_path, {**cfg, "git_revision": "other"})  # provenance is ignored
    assert identity.is_done(
        tmp_path, {**cfg, "gail": {"hidden": [100, 100], "lr": 0.01, "ent_reg": 0.001}}
    )  # defaults filled in
    assert not identity.is_done(tmp_path, {**cfg, "gail": {"lr": 0.02}})
    assert not identity.is_done(tmp_path, {**cfg, "seed": 1})
    (tmp_path / "eval.json").write_text("{broken")
    assert not identity.is_done(tmp_path, cfg)


def test_sampler_settings_recorded_of_older_revisions_are_the_same_experiment():
    # Configs of older revisions kept `backend` and `num_envs` inside `trpo` (TRPO runs) or a
    # top-level `backend` (BC, evaluated with that backend's default number of envs).
    trpo = {"iterations": 5}
    new = {"task": "acrobot", "algo": "gail", "trpo": trpo,
           "sampler": {"backend": "envpool", "num_envs": 32}}  # fmt: skip
    old = {"task": "acrobot", "algo": "gail",
           "trpo": {**trpo, "backend": "envpool", "num_envs": 32}}  # fmt: skip
    assert identity.comparable(old) == identity.comparable(new)
    assert identity.comparable({**old, "trpo": {**trpo, "num_envs": 16}}) == identity.comparable(
        {**new, "sampler": {"backend": "gymnasium", "num_envs": 16}}
    )  # before `backend` existed
    assert identity.comparable({**old, "trpo": {**trpo, "num_envs": 8}}) != identity.comparable(new)
    for task, n in (("acrobot", 32), ("hopper", 16)):
        bc_old = {"task": task, "algo": "bc", "bc": {"steps": 10}, "backend": "envpool"}
        bc_new = {"task": task, "algo": "bc", "bc": {"steps": 10},
                  "sampler": {"backend": "envpool", "num_envs": n}}  # fmt: skip
        assert identity.comparable(bc_old) == identity.comparable(bc_new)
    assert identity.comparable({**bc_old, "backend": "gymnasium"}) != identity.comparable(bc_new)


def test_recorded_staleness_rule():
    cfg = {"algo_version": 2, "dataset": {"sha256": "a"}}
    assert runs.recorded_staleness(cfg, 2, "a") is None
    assert runs.recorded_staleness(cfg, 3, "a") == "older algorithm"
    assert runs.recorded_staleness({"dataset": {"sha256": "a"}}, 2, "a") == "older algorithm"
    assert runs.recorded_staleness(cfg, 2, "b") == "dataset resampled"
    assert runs.recorded_staleness(cfg, None, None) is None  # nothing to compare with


def test_read_json_names_the_file(tmp_path):
    with pytest.raises(runs.ImitateError, match="missing file"):
        runs.read_json(tmp_path / "nope.json")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(runs.ImitateError, match="corrupt JSON in .*bad.json"):
        runs.read_json(tmp_path / "bad.json")


def test_overrides_are_typed_and_checked():
    cfg = config.apply_overrides(config.TRPOConfig(), ["max_kl=0.02", "cg_iters=5"])
    assert (cfg.max_kl, cfg.cg_iters) == (0.02, 5)
    with pytest.raises(ValueError):
        config.apply_overrides(config.TRPOConfig(), ["no_such_field=1"])
    with pytest.raises(ValueError):
        config.apply_overrides(config.TRPOConfig(), ["max_kl"])


@pytest.mark.parametrize(
    "item, match",
    [
        ("max_kl=nan", "not a finite number"),  # nan passes `max_kl <= 0`
        ("gamma=inf", "not a finite number"),
        ("hidden=-5", "widths must be positive"),  # torch would raise deep inside make_policy
        ("hidden=64,0", "widths must be positive"),
        ("gamma=1.5", r"must be in \[0, 1\]"),
        ("lam=-0.1", r"must be in \[0, 1\]"),
    ],
)
def test_impossible_overrides_are_refused(item, match):
    with pytest.raises(ValueError, match=match):
        config.apply_overrides(config.TRPOConfig(), [item])


def test_the_cpu_is_recorded_by_model_name_and_by_family_model_and_widest_isa(monkeypatch):
    from imitate.store import runs

    zen4 = {"model name": "AMD EPYC", "cpu family": "25", "model": "17",
            "flags": "fpu sse4_2 avx avx2 avx512f avx512_bf16"}  # fmt: skip
    reads = []
    monkeypatch.setattr(runs, "cpuinfo", lambda: reads.append(1) or zen4)
    assert runs.cpu_model() == "AMD EPYC" and runs.cpu_id() == "25/17 avx512f"
    reads.clear()
    v = runs.package_versions()
    assert len(reads) == 1  # one read of /proc/cpuinfo serves both fields
    assert v["cpu"] == "AMD EPYC" and v["cpu_id"] == "25/17 avx512f"
    monkeypatch.setattr(runs, "cpuinfo", lambda: zen4 | {"model": "1", "flags": "sse4_2 avx2"})
    assert runs.cpu_id() == "25/1 avx2"
    # no /proc/cpuinfo (not Linux): neither is recorded, rather than a guess
    monkeypatch.setattr(runs, "cpuinfo", dict)
    assert runs.cpu_model() is None and runs.cpu_id() is None
    assert "cpu" not in runs.package_versions() and "cpu_id" not in runs.package_versions()


def test_cpuinfo_reads_the_first_processor_block(tmp_path, monkeypatch):
    from imitate.store import runs

    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nmodel name\t: A\ncpu family\t: 6\n\nprocessor\t: 1\n"
                    "model name\t: B\n")  # fmt: skip
    real = runs.Path
    monkeypatch.setattr(runs, "Path", lambda p: info if p == "/proc/cpuinfo" else real(p))
    assert runs.cpuinfo() == {"processor": "0", "model name": "A", "cpu family": "6"}
    assert runs.cpu_id() == "6/?"


def test_git_revision_names_this_checkout_and_sees_its_changes(tmp_path):
    import subprocess

    from imitate.store.runs import git_revision

    repo = Path(__file__).resolve().parents[2]
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True)
    if head.returncode != 0:
        pytest.skip("not a git checkout")
    cmd = ["git", "status", "--porcelain", "--untracked-files=no", "--", "imitate"]
    status = subprocess.run(cmd, cwd=repo, capture_output=True, text=True).stdout
    expected = head.stdout.strip() + ("-dirty" if status.strip() else "")
    assert git_revision() == expected


def test_file_sha256_reads_in_pieces_and_cached_digest_follows_the_file(tmp_path):
    path = tmp_path / "demos.npz"
    data = bytes(range(256)) * 9000  # 2.2 MiB: three pieces
    path.write_bytes(data)
    assert file_sha256(path) == hashlib.sha256(data).hexdigest()
    assert cached_digest(path) == hashlib.sha256(data).hexdigest()
    path.write_bytes(data[:-1])  # another size: hashed again, not taken from the cache
    assert cached_digest(path) == hashlib.sha256(data[:-1]).hexdigest()
    assert cached_digest(tmp_path / "missing.npz") is None
    (tmp_path / "pairs.npz").write_bytes(b"not a zip")  # a pairs file with no readable hash
    assert cached_digest(tmp_path / "pairs.npz") is None
