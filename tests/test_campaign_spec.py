"""Campaign specs: validation errors (field, value, what is allowed), sampling (seeded, the
documented draw order), grid sizes, derived quantities.  No run is simulated here."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from epw_campaign import runner
from epw_campaign.sampling import sample
from epw_campaign.spec import SpecError, load_spec, parse_spec
from epw_plant.params import EPWParams
from epw_sil.cli.campaign import main

METRICS = runner.metric_names()


def spec(**kw):
    return parse_spec(kw, metrics=METRICS)


@pytest.mark.parametrize(("data", "fragment"), [
    ({"colour": 1}, "unknown key 'colour'; allowed: name"),
    ({"runs": 0}, "spec runs=0: must be an integer in [1, "),
    ({"runs": 2.5}, "spec runs=2.5: must be an integer"),
    ({"seed": -1}, "spec seed=-1: must be an integer >= 0"),
    ({"vary": {"plant.params.M": {"uniform": [2, 1]}}}, "hi > lo"),
    ({"vary": {"plant.params.M": {"normal": [1, 0]}}}, "std > 0"),
    ({"vary": {"plant.params.M": {"poisson": 3}}}, "must be one of {uniform: ...}"),
    ({"vary": {"plant.params.M": {"uniform": [1]}}}, "a list of two numbers"),
    ({"vary": {"plnt.params.M": {"uniform": [1, 2]}}}, "unknown scenario key 'plnt'"),
    ({"vary": {"plant.params.Mass": {"uniform": [1, 2]}}}, "unknown parameter(s) Mass"),
    ({"vary": {"plant.params.M": {"uniform": [-5, -1]}}}, "parameter M=-5.0: must be"),
    ({"vary": {"ts": {"grid": []}}}, "non-empty list"),
    ({"vary": {"ts": {"grid": [0.001, 0.001]}}}, "distinct"),
    ({"vary": {"controller.kind": {"grid": ["fsmc", "pid"]}}}, "kind='pid'"),
    ({"vary": {"controller.kind": {"scale": {"grid": ["fsmc"]}}}}, "must be a number"),
    ({"vary": {"ts": {"grid": [0.001, 0.002]}}, "runs": 3}, "must be 1 when nothing"),
    ({"bounds": {"max_e": {"max": 1}}}, "bounds 'max_e': unknown metric; allowed: "),
    ({"bounds": {"peak_abs_v": {"below": 1}}}, "must be {max: x}, {min: x} or both"),
    ({"bounds": {"peak_abs_v": {"min": 2, "max": 1}}}, "min must be <= max"),
    ({"controller": "pid"}, "spec controller='pid': must be one of fsmc, smc"),
    ({"fixed": {"tss": 1}}, "spec fixed 'tss': unknown scenario key"),
    ({"report": {"error": "nope"}}, "spec report error='nope': unknown metric"),
])
def test_spec_errors_name_field_value_and_rule(data, fragment):
    with pytest.raises(SpecError) as exc:
        spec(**data)
    assert fragment in str(exc.value)


def test_cli_bad_spec_is_one_line_exit_2(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"vary": {"plant.params.M": {"uniform": [2, 1]}}}))
    assert main([str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("epw-campaign: error: vary plant.params.M.uniform=[2, 1]")
    assert "\n" not in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
    assert main([str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "o")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_sampling_follows_the_documented_generator():
    s = spec(seed=7, runs=5, vary={"plant.params.M": {"scale": {"uniform": [0.8, 1.2]}},
                                   "plant.params.R_s": {"normal": [2.56, 0.1]}})
    runs = sample(s)
    rng = np.random.default_rng(7)
    pairs = [(rng.uniform(0.8, 1.2), rng.normal(2.56, 0.1)) for _ in range(5)]
    m, r = [p[0] for p in pairs], [p[1] for p in pairs]
    assert [x.values["plant.params.M.scale"] for x in runs] == m
    assert [x.values["plant.params.R_s"] for x in runs] == r
    # the first draws do not depend on how many there are
    three = sample(spec(seed=7, runs=3, vary={
        "plant.params.M": {"scale": {"uniform": [0.8, 1.2]}},
        "plant.params.R_s": {"normal": [2.56, 0.1]}}))
    assert [x.values for x in three] == [x.values for x in runs[:3]]
    table1_m = EPWParams().M
    for x, f in zip(runs, m):
        assert x.scenario["plant"]["params"]["M"] == f * table1_m


def test_same_seed_same_runs_other_seed_other_runs():
    vary = {"plant.inertia_scale": {"uniform": [0.5, 1.5]}, "grade.peak": {"normal": [0.1, 0.02]}}
    a, b = sample(spec(seed=1, runs=20, vary=vary)), sample(spec(seed=1, runs=20, vary=vary))
    c = sample(spec(seed=2, runs=20, vary=vary))
    assert [x.values for x in a] == [x.values for x in b]
    assert [x.scenario for x in a] == [x.scenario for x in b]
    assert all(x.values != y.values for x, y in zip(a, c))


def test_grid_is_the_cartesian_product_times_the_draws():
    s = spec(runs=4, vary={"ts": {"grid": {"start": 0.001, "stop": 0.003, "num": 3}},
                           "controller.kind": {"grid": ["fsmc", "smc"]},
                           "plant.params.R_s": {"uniform": [2, 3]}})
    runs = sample(s)
    assert s.n_runs == len(runs) == 4 * 3 * 2
    assert [r.index for r in runs] == list(range(24))
    combos = {(r.draw, r.values["ts"], r.values["controller.kind"]) for r in runs}
    assert len(combos) == 24
    # one draw's grid points share its random values (FSMC and SMC over the same runs)
    for d in range(4):
        assert len({r.values["plant.params.R_s"] for r in runs if r.draw == d}) == 1
    assert sorted({r.values["ts"] for r in runs}) == pytest.approx([0.001, 0.002, 0.003])


def test_grid_only_spec_has_one_run_per_point():
    s = spec(vary={"ts": {"grid": [0.001, 0.002, 0.004]}})
    assert [r.scenario["ts"] for r in sample(s)] == [0.001, 0.002, 0.004]


def test_derived_grade_and_steering_peaks_scale_the_base_profiles():
    s = spec(runs=2, vary={"grade.peak": {"uniform": [0.0, 0.15]},
                           "steering.peak_deg": {"grid": [-2.0, 3.0]}})
    for r in sample(s):
        g = r.values["grade.peak"]
        assert r.scenario["grade"]["points"] == [[4.5, 0.0], [5.5, pytest.approx(g)]]
        assert r.scenario["steering"]["points_deg"][1] == [7.5, r.values["steering.peak_deg"]]


def test_fixed_params_add_to_the_scenario_file_and_resolved_spec_reloads(tmp_path):
    (tmp_path / "base.yaml").write_text("plant: {params: {R_s: 2.7}}\n")
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump({
        "scenario": "base.yaml", "fixed": {"plant": {"params": {"L_q": 0.006}}}, "seed": 4,
        "runs": 3, "vary": {"plant.params.M": {"scale": {"uniform": [0.9, 1.1]}}}}))
    s = load_spec(path, metrics=METRICS)
    params = sample(s)[0].scenario["plant"]["params"]
    assert params["R_s"] == 2.7 and params["L_q"] == 0.006 and "M" in params
    again = tmp_path / "resolved" / "spec.yaml"
    again.parent.mkdir()
    again.write_text(yaml.safe_dump(s.resolved()))
    s2 = load_spec(again, metrics=METRICS)
    assert [r.scenario for r in sample(s2)] == [r.scenario for r in sample(s)]


def test_bounds_hold_at_their_ends_and_for_an_event_that_did_not_happen():
    (b,) = spec(bounds={"fault_t": {"min": 1.0, "max": 2.0}}).bounds
    assert b.holds(1.0) and b.holds(2.0) and not b.holds(0.999) and not b.holds(2.001)
    assert b.holds(None)
    assert b.text() == "fault_t >= 1 and fault_t <= 2"


def test_sensor_keys_and_the_controllers_model_vary_without_code():
    s = spec(runs=2, vary={"controller.model.phi_f": {"scale": {"uniform": [0.95, 1.05]}},
                           "sensors.encoder_lines": {"grid": [0, 2500]}})
    runs = sample(s)
    assert len(runs) == 4
    for r in runs:
        f = r.values["controller.model.phi_f.scale"]
        assert r.scenario["controller"]["model"]["phi_f"] == f * EPWParams().phi_f
        assert r.scenario["sensors"]["encoder_lines"] == r.values["sensors.encoder_lines"]
        assert "phi_f" not in r.scenario["plant"]["params"]  # the plant's truth untouched
