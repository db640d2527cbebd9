"""Refactors change no number: tiny runs of every algorithm, byte for byte."""

import json

import pytest
from golden_outputs import GOLDEN, machine, machines, produce, record_for, records


@pytest.mark.slow
def test_golden_outputs(tmp_path):
    golden = json.loads(GOLDEN.read_text())
    rec = record_for(golden, machine())
    if rec is None:
        seen = [m for r in records(golden) for m in machines(r)]
        pytest.skip(f"golden outputs were recorded on {seen}, not {machine()}")
    got = produce(tmp_path)
    assert got.keys() == rec["digests"].keys()
    changed = [k for k in got if got[k] != rec["digests"][k]]
    assert not changed, f"outputs changed: {changed}"


INTEL = {"cpu": "Intel(R) Xeon(R) Processor", "machine": "x86_64", "torch": "2.13.0+cpu"}
EPYC = {"cpu": "AMD EPYC", "machine": "x86_64", "torch": "2.13.0+cpu", "isa": "AVX2",
        "family": "25/1", "caches": "1:32K 1:32K 2:512K 3:32768K"}  # fmt: skip


def test_each_machine_is_compared_with_its_own_record():
    golden = {"records": [{"machines": [INTEL], "digests": {"a": "1"}},
                          {"machines": [EPYC], "digests": {"a": "2"}}]}  # fmt: skip
    # an entry recorded before the hardware keys existed matches on the keys it has
    assert record_for(golden, INTEL | {"isa": "AVX512", "family": "6/85"})["digests"] == {"a": "1"}
    assert record_for(golden, dict(EPYC))["digests"] == {"a": "2"}
    # the same vague model name on another microarchitecture or cache is another machine
    assert record_for(golden, EPYC | {"family": "23/49"}) is None
    assert record_for(golden, EPYC | {"caches": "1:32K 1:32K 2:1024K 3:32768K"}) is None
    assert record_for(golden, INTEL | {"torch": "2.14.1+cpu"}) is None


def test_a_file_from_before_records_reads_as_one_record():
    old = {"machines": [INTEL], "digests": {"a": "1"}}
    assert records(old) == [{"machines": [INTEL], "digests": {"a": "1"}}]
    assert record_for({"machine": INTEL, "digests": {"a": "1"}}, INTEL)["digests"] == {"a": "1"}


def test_this_machine_names_its_hardware():
    here = machine()
    assert here["isa"] and here["cpu"]
    assert {"python", "torch", "numpy", "mujoco", "gymnasium"} <= here.keys()


def test_the_golden_machine_reads_the_family_through_the_runs_parser(monkeypatch):
    from imitate.store import runs

    monkeypatch.setattr(runs, "cpuinfo", lambda: {"model name": "X", "cpu family": "25",
                                                  "model": "17"})  # fmt: skip
    assert machine()["family"] == "25/17" and machine()["cpu"] == "X"
    # no /proc/cpuinfo (not Linux): no family is recorded rather than "?/?"
    monkeypatch.setattr(runs, "cpuinfo", dict)
    assert "family" not in machine() and "caches" not in machine()
