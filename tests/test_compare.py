"""`rmib compare`: runs side by side (rmib.io.compare)."""

import json
import subprocess
import sys

import pytest

from rmib.io.compare import change, compare_runs, flat_case
from rmib.io.results import RunDirError


def _run(path, case: dict, summary: dict):
    path.mkdir()
    (path / "case.json").write_text(json.dumps(case))
    (path / "summary.json").write_text(json.dumps(summary))
    return path


CASE = {"name": "a", "ice": {"thickness": 0.3}, "water": {"heave_added_mass": 0.0, "current": [0.0, 0.0]},
        "structure": [{"kind": "sphere", "radius": 25.0}], "mesh": {"seed": 0}}
SUMMARY = {"status": "completed", "time": 6.0, "broken_bond_count": 65, "wall_s_total": 30.0,
           "structures": {"sphere": {"fy_mean": -9689.0, "fy_peak": -15600.0}}, "pieces": {"piece_count": 6},
           "provenance": {"code_version": "x"}}


@pytest.fixture
def two_runs(tmp_path):
    a = _run(tmp_path / "a", CASE, SUMMARY)
    b_case = {**CASE, "name": "b", "water": {"heave_added_mass": 1.0, "current": [0.1, 0.0]},
              "structure": [{"kind": "sphere", "radius": 20.0}]}
    b_summary = {**SUMMARY, "broken_bond_count": 73, "structures": {"sphere": {"fy_mean": -10580.0,
                                                                               "fy_peak": -20390.0}},
                 "provenance": {"code_version": "y"}}
    return a, _run(tmp_path / "b", b_case, b_summary)


def test_the_case_keys_set_differently_and_the_metrics(two_runs):
    c = compare_runs(two_runs)
    assert c.case == [("water.heave_added_mass", [0.0, 1.0]), ("water.current", [[0.0, 0.0], [0.1, 0.0]]),
                      ("structure.0.radius", [25.0, 20.0])]  # not the name: it labels a run
    rows = dict(c.metrics)
    assert rows["status"] == ["completed", "completed"] and rows["broken_bond_count"] == [65, 73]
    assert rows["sphere.fy_peak"] == [-15600.0, -20390.0] and "sphere.fx_mean" not in rows  # in neither run
    assert list(rows)[:3] == ["status", "time", "broken_bond_count"]
    every = dict(compare_runs(two_runs, every=True).metrics)
    assert set(every) == {"broken_bond_count", "sphere.fy_mean", "sphere.fy_peak"}  # provenance left out
    chosen = compare_runs(two_runs, metrics=["pieces.*", "*.fy_mean"]).metrics
    assert [k for k, _ in chosen] == ["pieces.piece_count", "sphere.fy_mean"]


def test_change_is_of_the_magnitude():
    assert change(-15600.0, -20390.0) == "+30.7 %" and change(65, 73) == "+12.3 %"
    assert change(10.0, 5.0) == "-50.0 %"
    assert change(0.0, 1.0) == change(-1.0, 2.0) == change("a", "b") == change(None, 1.0) == change(True, 1) == ""


def test_flat_case_indexes_lists_of_tables():
    flat = flat_case({"structure": [{"radius": 1.0}, {"radius": 2.0}], "run": {"extreme_load_exposures": [600.0]}})
    assert flat == {"structure.0.radius": 1.0, "structure.1.radius": 2.0, "run.extreme_load_exposures": [600.0]}


def test_cli_prints_both_tables_and_refuses_a_non_run(two_runs, tmp_path):
    run = lambda *a: subprocess.run([sys.executable, "-m", "rmib.cli", "compare", *a], capture_output=True,  # noqa: E731
                                    text=True)
    ok = run(*map(str, two_runs))
    assert ok.returncode == 0, ok.stderr
    assert "water.heave_added_mass" in ok.stdout and "broken_bond_count" in ok.stdout and "+12.3 %" in ok.stdout
    one = run(str(two_runs[0]))
    assert one.returncode == 2 and "at least two" in one.stderr
    (tmp_path / "empty").mkdir()
    bad = run(str(two_runs[0]), str(tmp_path / "empty"))
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "summary.json is missing" in bad.stderr
    with pytest.raises(RunDirError):
        compare_runs([two_runs[0], tmp_path / "empty"])
