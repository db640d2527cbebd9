"""Refactors change no number: tiny runs of every algorithm, byte for byte (issue 16)."""

import json

import pytest
from golden_outputs import GOLDEN, machine, machines, produce


@pytest.mark.slow
def test_golden_outputs(tmp_path):
    golden = json.loads(GOLDEN.read_text())
    if machine() not in machines(golden):
        pytest.skip(f"golden outputs were recorded on {machines(golden)}, not {machine()}")
    got = produce(tmp_path)
    assert got.keys() == golden["digests"].keys()
    changed = [k for k in got if got[k] != golden["digests"][k]]
    assert not changed, f"outputs changed: {changed}"
