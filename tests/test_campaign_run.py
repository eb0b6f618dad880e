"""Campaign runs: the table (schema, verdicts, an unstable run kept without NaN), the same
table again from the same spec and seed on any number of workers, ``--only`` and the row's
scenario file reproduce a row to 1e-9, the report.  Short scenarios (0.3-1 s simulated)."""

from __future__ import annotations

import math

import pyarrow.parquet as pq
import pytest
import yaml

from epw_campaign import execute, parse_spec, runner
from epw_campaign.execute import select
from epw_campaign.quantity import build
from epw_sil.cli.campaign import main
from epw_sim.batch import run_one
from epw_sim.scenario import load_scenario

METRICS = runner.metric_names()
SPEC = {
    "name": "t", "seed": 5, "runs": 2, "batch_size": 2,
    "fixed": {"duration": 1.0},
    "vary": {"plant.params.M": {"scale": {"uniform": [0.8, 1.2]}},
             "grade.peak": {"uniform": [0.0, 0.15]},
             "ts": {"grid": [0.001, 0.02]}},
    "bounds": {"max_abs_e_m": {"max": 1e-4}, "peak_abs_v": {"max": 150}},
}


@pytest.fixture(scope="module")
def spec():
    return parse_spec(SPEC, metrics=METRICS)


@pytest.fixture(scope="module")
def tab(spec):
    return execute(spec, select(spec), workers=1)


def test_table_schema_and_verdicts(tab, spec):
    names = tab.column_names
    assert names[:5] == ["run", "draw", "plant.params.M.scale", "grade.peak", "ts"]
    assert names[-2:] == ["verdict", "violations"]
    assert set(METRICS) <= set(names)
    assert tab["run"].to_pylist() == list(range(4))
    rows = tab.to_pylist()
    for r in rows:
        if r["ts"] == 0.02:  # G·K·Ts ≈ 5.6: the surface loop diverges, the drive stops
            assert r["verdict"] == "unstable" and not r["stable"]
        else:
            assert r["stable"] and r["verdict"] in ("ok", "out_of_bounds")
            assert (r["verdict"] == "ok") == (r["max_abs_e_m"] <= 1e-4)
    for name in names:  # never NaN; floats finite (a time that did not happen is null)
        for v in tab[name].to_pylist():
            assert not (isinstance(v, float) and not math.isfinite(v)), (name, v)
    for r in rows:  # the unstable run keeps its parameters
        assert r["plant.params.M.scale"] is not None and r["grade.peak"] is not None


def test_rows_equal_the_scalar_core_of_their_scenario(tab, spec):
    runs = select(spec)
    for r, row in zip(runs, tab.to_pylist()):
        want = run_one(build(r.scenario, "t")).as_dict()
        for k, v in want.items():
            assert row[k] == pytest.approx(v, rel=0, abs=1e-9) if isinstance(v, float) \
                else row[k] == v


def test_same_spec_and_seed_identical_table_whatever_the_workers(tab, spec):
    assert execute(spec, select(spec), workers=2).equals(tab)


def test_cli_only_reproduces_a_row_and_its_simulate_scenario(tmp_path, capsys):
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(SPEC))
    out = tmp_path / "full"
    assert main([str(path), "--out", str(out), "--no-progress", "--workers", "1"]) == 0
    full = pq.read_table(out / "runs.parquet").to_pylist()
    assert (out / "report.md").read_text().count("## Worst runs") == 1
    assert (out / "hist.png").stat().st_size > 0 and (out / "scatter.png").stat().st_size > 0
    resolved = yaml.safe_load((out / "spec.yaml").read_text())
    assert resolved["seed"] == 5 and resolved["runs"] == 2
    capsys.readouterr()
    one = tmp_path / "one"
    assert main([str(out / "spec.yaml"), "--only", "2", "--out", str(one), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    row = pq.read_table(one / "runs.parquet").to_pylist()
    assert len(row) == 1 and row[0]["run"] == 2
    for k, v in full[2].items():
        if isinstance(v, float):
            assert row[0][k] == pytest.approx(v, rel=0, abs=1e-9), k
        else:
            assert row[0][k] == v, k
    scen = one / "run_2.yaml"
    assert f"scripts/simulate.py --scenario {scen} --no-bag" in printed
    # what simulate runs from that file: the same scenario, the same metrics
    again = run_one(load_scenario(scen)).as_dict()
    assert again["max_abs_e_m"] == pytest.approx(full[2]["max_abs_e_m"], rel=0, abs=1e-9)
    assert again["peak_abs_v"] == pytest.approx(full[2]["peak_abs_v"], rel=0, abs=1e-9)


def test_cli_refuses_bad_options(tmp_path, capsys):
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(SPEC))
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    assert main([str(path), "--out", str(tmp_path / "full")]) == 2
    assert "not an empty folder" in capsys.readouterr().err
    assert main([str(path), "--out", str(tmp_path / "o"), "--only", "99"]) == 2
    assert "--only 99: must be a run index in [0, 3]" in capsys.readouterr().err
    assert main([str(path), "--out", str(tmp_path / "o"), "--scheduler", "tcp://x:1"]) == 2
    assert "only with --backend dask" in capsys.readouterr().err
