"""Where a dataset lies among other draws of its expert: the report's arithmetic, exactly."""

import json

import numpy as np
import pytest

from imitate.registry.tasks import get_task
from imitate.report.dataset_draws import draws_table, first_k_shares, share_at_or_below
from imitate.report.reference import paper_datasets


def test_share_at_or_below_counts_ties_as_below():
    assert share_at_or_below([1, 2, 3, 4], 2) == 0.5
    assert share_at_or_below([1, 2, 3, 4], 0.5) == 0.0
    assert share_at_or_below([1, 2, 3, 4], 4) == 1.0
    with pytest.raises(ValueError, match="no draws"):
        share_at_or_below([], 1.0)


def test_first_k_shares_by_hand():
    task = get_task("mountaincar")  # sizes 1, 4, 7, 10; 16 stored
    draws = [[-100.0 - i] * 16 for i in range(5)]  # draw i: every trajectory -100 - i
    dataset = [-90.0] + [-110.0] * 15
    paper = np.array([-102.0] * 16)
    rows = first_k_shares(task, {"returns": draws, "dataset": {"returns": dataset}}, paper, -1.0)
    assert [r["k"] for r in rows] == [1, 4, 7, 10, 16]
    first = rows[0]
    assert first["median"] == -102.0 and first["dataset"] == -90.0 and first["share"] == 1.0
    assert first["low"] == pytest.approx(-103.9) and first["high"] == pytest.approx(-100.1)
    assert first["paper"] == -102.0 and first["paper_share"] == 0.6  # -104, -103, -102 of five
    assert rows[1]["dataset"] == pytest.approx((-90 - 330) / 4) and rows[1]["share"] == 0.0
    assert rows[-1]["paper"] == -102.0  # the paper's trajectories, not the whole-dataset mean
    whole = first_k_shares(task, {"returns": draws, "dataset": {"returns": dataset}}, None, -101.5)
    assert "paper" not in whole[0] and whole[-1]["paper"] == -101.5
    assert whole[-1]["paper_share"] == 0.6  # -102, -103, -104
    with pytest.raises(ValueError, match="no draws"):
        first_k_shares(task, {"returns": [], "dataset": {"returns": dataset}})


def test_the_paper_datasets_are_table_1s_expert_column():
    got = {t: (len(r), round(r.mean(), 2), round(r.std(), 2)) for t, r in paper_datasets().items()}
    assert got["mountaincar"] == (16, -98.75, 8.71) and got["acrobot"] == (16, -75.25, 10.94)
    assert got["reacher"] == (21, -4.09, 1.70) and got["humanoid"] == (243, 9575.40, 1750.80)
    assert got["cartpole"] == (16, 200.0, 0.0)


def test_the_authors_rows_carry_the_paper_dataset(tmp_path):
    d = tmp_path / "authors/data/mountaincar"
    d.mkdir(parents=True)
    (d / "meta.json").write_text(json.dumps({"demos_sha256": "a"}))
    rec = {"returns": [[-99.0] * 16, [-101.0] * 16],
           "dataset": {"returns": [-104.0] * 16, "demos_sha256": "a"}}  # fmt: skip
    (d / "draws.json").write_text(json.dumps(rec))
    (tmp_path / "data/acrobot").mkdir(parents=True)
    (tmp_path / "data/acrobot/draws.json").write_text("{broken")  # skipped, not fatal
    table = draws_table(tmp_path)
    assert list(table["experts"]) == ["authors' experts"] * 5
    first = table.iloc[0]
    assert first["paper's dataset"] == -88.0  # the paper's first MountainCar trajectory
    assert first["paper's: share at or below"] == "100.0%"
    assert table.iloc[-1]["paper's dataset"] == -98.75  # its whole 16
    assert first["dataset: share of draws at or below"] == "0.0%"


def test_a_bc_cells_spread_from_draw_to_draw_as_a_diagnosis_line(tmp_path):
    from imitate.report.dataset_draws import bc_draws_lines, bc_draws_table

    d = tmp_path / "authors/data/cartpole"
    d.mkdir(parents=True)
    # three draws of two BC runs: cells 50, 100 and 150; the paper's CartPole k=1 is 71.94
    cells = {"1": [[40.0, 60.0], [100.0, 100.0], [150.0, 150.0]]}
    rec = {"returns": [[200.0] * 16] * 3, "dataset": {"returns": [200.0] * 16},
           "bc": {"version": 1, "seeds": 2, "cells": cells}}  # fmt: skip
    (d / "draws.json").write_text(json.dumps(rec))
    assert bc_draws_lines(tmp_path, "cartpole", 1) == [
        "- BC from draw to draw on authors' experts (`imitate draws --bc`): 3 draws of 2 runs, "
        "median cell 100.00, 95% of draws within 52.50 to 147.50; the cell on the dataset "
        "itself (—) at or above — of them, the paper's (71.94) at or above 33.3%"
    ]
    assert bc_draws_lines(tmp_path, "cartpole", 4) == []  # no BC on the draws at k=4
    # a table built once (diagnose --all, many cells) gives the same lines as one built per call
    table = bc_draws_table(tmp_path)
    assert bc_draws_lines(tmp_path, "cartpole", 1, table) == bc_draws_lines(tmp_path, "cartpole", 1)
    assert bc_draws_lines(tmp_path, "cartpole", 1, table.iloc[:0]) == []
