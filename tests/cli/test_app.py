"""The command line: bad input is one clear line and a non-zero exit, never a traceback."""

import json

import pytest
from typer.testing import CliRunner

from imitate.cli.app import app

runner = CliRunner()


def _fails(args, match):
    result = runner.invoke(app, args)
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and match in lines[0], result.output
    return result


def test_tasks_lists_all_nine():
    result = runner.invoke(app, ["tasks"])
    assert result.exit_code == 0
    for name in ("cartpole", "humanoid", "Walker2d-v5", "Acrobot-v0"):
        assert name in result.output


def test_unknown_task(tmp_path):
    _fails(["train-expert", "pong", "--results", str(tmp_path)], "unknown task 'pong'")


@pytest.mark.parametrize("n", ["0", "-3"])
def test_non_positive_iterations(tmp_path, n):
    _fails(
        ["train-expert", "cartpole", "--iterations", n, "--results", str(tmp_path)],
        "--iterations must be positive",
    )


def test_unwritable_results_directory(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")  # a directory cannot be made under a file, even as root
    _fails(["train-expert", "cartpole", "--results", str(blocker / "sub")], "not writable")
    assert blocker.read_text() == "x"


def test_corrupt_checkpoint_on_resume(tmp_path):
    ckpt = tmp_path / "experts/cartpole/checkpoint.pt"
    ckpt.parent.mkdir(parents=True)
    ckpt.write_bytes(b"not a checkpoint")
    _fails(["train-expert", "cartpole", "--results", str(tmp_path)], "corrupt file")
    assert not (tmp_path / "experts/cartpole/eval.json").exists()
    assert ckpt.read_bytes() == b"not a checkpoint"  # nothing was overwritten


# Garbage makes torch.load raise KeyError, IndexError, EOFError, struct.error or, after a
# warning about an unknown pickle protocol, UnpicklingError: each must still be one line.
@pytest.mark.parametrize(
    "garbage", [b"hello", b"root:x:0:0:root:/root:/bin/bash\n", b"", b"]G", b"\x80\xa1junk"]
)
def test_garbage_policy_file(tmp_path, garbage):
    bad = tmp_path / "policy.pt"
    bad.write_bytes(garbage)
    _fails(["evaluate", "hopper", "--policy", str(bad)], f"corrupt file {bad}")


def test_a_directory_for_a_policy_file(tmp_path):
    _fails(["evaluate", "hopper", "--policy", str(tmp_path)], "is a directory, not a file")


@pytest.mark.parametrize("cmd", [["run", "gail", "cartpole", "--trajectories", "1"],
                                 ["train-expert", "cartpole"], ["sample-data", "cartpole"],
                                 ["evaluate", "cartpole", "--random"]])  # fmt: skip
def test_negative_seed_is_refused_before_anything_is_written(tmp_path, cmd):
    _fails([*cmd, "--seed", "-1", "--results", str(tmp_path)], "--seed must be >= 0, got -1")
    assert list(tmp_path.iterdir()) == []  # no seed--1 run directory


def test_run_all_without_algorithms(tmp_path):
    args = ["run-all", "--tasks", "cartpole", "--algos", " , ", "--dry-run"]
    _fails([*args, "--results", str(tmp_path)], "no algorithms given")


def test_bad_override(tmp_path):
    _fails(
        ["train-expert", "cartpole", "--set", "nonsense=1", "--results", str(tmp_path)],
        "bad override",
    )


def test_evaluate_random_and_missing_policy(tmp_path):
    result = runner.invoke(app, ["evaluate", "mountaincar", "--random", "--episodes", "3"])
    assert result.exit_code == 0
    assert json.loads(result.output)["mean"] == -200.0
    _fails(["evaluate", "cartpole", "--results", str(tmp_path)], "missing file")
    out = tmp_path / "data/mountaincar/random.json"  # what Table 1 reads before a dataset exists
    args = ["evaluate", "mountaincar", "--random", "--episodes", "3", "--json", str(out)]
    assert runner.invoke(app, args).exit_code == 0
    record = json.loads(out.read_text())
    assert record["task"] == "mountaincar" and record["policy"] == "random"
    assert record["returns"] == [-200.0] * 3 and {"git_revision", "versions"} <= set(record)


def test_train_then_evaluate(tmp_path):
    args = ["--results", str(tmp_path)]
    result = runner.invoke(app, ["train-expert", "cartpole", "--iterations", "2", *args])
    assert result.exit_code == 0 and "cartpole expert" in result.output
    result = runner.invoke(app, ["evaluate", "cartpole", "--episodes", "5", *args])
    assert result.exit_code == 0 and json.loads(result.output)["episodes"] == 5
    policy = tmp_path / "experts/cartpole/policy.pt"
    _fails(["evaluate", "acrobot", "--policy", str(policy)], "not 'acrobot'")


def test_report_into_an_impossible_directory_is_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    (tmp_path / "runs").mkdir()  # something to report on, so that --out is what fails
    _fails(["report", "--results", str(tmp_path), "--out", str(blocker / "out")], "file")


def _readme_synopses() -> dict[str, str]:
    """The README's Commands block: each command's synopsis, continuation lines included."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    block = text.split("## Commands", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    synopses: dict[str, str] = {}
    name = None
    for line in block.splitlines():
        if line.startswith("imitate "):
            name = line.split()[1]
            synopses[name] = line
        elif name is not None:
            synopses[name] += " " + line
    return synopses


def test_readme_synopsis_names_every_option():
    # The README's synopsis is what a user reads first; an option it omits is one they never find.
    import typer.main

    synopses = _readme_synopses()
    group = typer.main.get_command(app)
    for name, command in group.commands.items():
        assert name in synopses, f"README has no synopsis for `imitate {name}`"
        words = set(synopses[name].split("#")[0].replace("[", " ").replace("]", " ").split())
        for param in command.params:
            for opt in getattr(param, "opts", []):
                # --results is documented once for every command, under the block.
                if opt.startswith("--") and opt not in ("--help", "--results"):
                    assert opt in words, f"README's `imitate {name}` synopsis omits {opt}"


def test_version_short_help_and_names_in_any_case(tmp_path):
    from imitate import __version__

    assert runner.invoke(app, ["--version"]).output.strip() == f"imitate {__version__}"
    assert "Usage: " in runner.invoke(app, ["-h"]).output
    assert "--trajectories" in runner.invoke(app, ["run", "-h"]).output
    # the report prints HalfCheetah and GAIL: both are understood as typed there
    args = ["run-all", "--tasks", "HalfCheetah,Classic", "--algos", "GAIL", "--preset", "smoke",
            "--dry-run", "--results", str(tmp_path)]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "halfcheetah" in result.output and "cartpole" in result.output
    typo = runner.invoke(app, ["evaluate", "halfcheeta", "--results", str(tmp_path)])
    assert typo.exit_code == 1 and "did you mean 'halfcheetah'?" in typo.output


@pytest.mark.parametrize(("args", "message"), [
    (["run", "gail", "cartpole"], "error: Missing option '--trajectories'. (see `"),
    (["run", "gail", "cartpole", "--trajectories", "x"],
     "error: Invalid value for '--trajectories'"),
    (["nosuch"], "error: No such command 'nosuch'."),
])  # fmt: skip
def test_a_usage_error_is_one_line_too(args, message):
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "imitate", *args], capture_output=True,
                          text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.startswith(message) and len(proc.stderr.strip().splitlines()) == 1
    assert "Traceback" not in proc.stderr and "╭" not in proc.stderr


def test_every_command_has_an_example_and_readable_metavars():
    import typer.main

    group = typer.main.get_command(app)
    for name, command in group.commands.items():
        assert "Example:" in (command.help or ""), f"`imitate {name} --help` shows no example"
        text = runner.invoke(app, [name, "--help"]).output
        for python_type in ("<bool>", "<str>", "<int>", "<list[str]>", "<path>"):
            assert python_type not in text, f"`imitate {name} --help` shows {python_type}"
    assert "<bool>" not in runner.invoke(app, ["--help"]).output
