"""Tests of epw_controller.fuzzy against an independent scikit-fuzzy Mamdani oracle."""

from __future__ import annotations

import ast
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import skfuzzy  # the oracle; a missing test dependency must fail, not skip

from epw_controller import fuzzy
from epw_controller.fuzzy import FuzzyMap, FuzzyParamError, FuzzyParams

# (sigma_max [m/s^2], u_max [V]): two deliberately different pairs.
PAIRS = [(2.0, 24.0), (0.35, 5.5)]
ORACLE_N_OUT = 2001  # fine output universe for the oracle


def oracle(sigmas: np.ndarray, s: float, u: float, n_out: int = ORACLE_N_OUT) -> np.ndarray:
    """Table 2 Mamdani FIS built with scikit-fuzzy; inputs are NOT clipped (shoulders do it)."""
    xin = np.linspace(-3.0 * s, 3.0 * s, 1201)  # contains every input breakpoint
    mf_in = [
        skfuzzy.trapmf(xin, [-3.0 * s, -3.0 * s, -s, -0.5 * s]),  # NB (shoulder)
        skfuzzy.trimf(xin, [-s, -0.5 * s, 0.0]),  # NS
        skfuzzy.trimf(xin, [-0.5 * s, 0.0, 0.5 * s]),  # Z
        skfuzzy.trimf(xin, [0.0, 0.5 * s, s]),  # PS
        skfuzzy.trapmf(xin, [0.5 * s, s, 3.0 * s, 3.0 * s]),  # PB (shoulder)
    ]
    y = np.linspace(-u, u, n_out)
    mf_out = [  # consequents in rule order NB->VB, NS->B, Z->M, PS->S, PB->VS
        skfuzzy.trimf(y, [0.5 * u, u, u]),  # VB (half triangle)
        skfuzzy.trimf(y, [0.0, 0.5 * u, u]),  # B
        skfuzzy.trimf(y, [-0.5 * u, 0.0, 0.5 * u]),  # M
        skfuzzy.trimf(y, [-u, -0.5 * u, 0.0]),  # S
        skfuzzy.trimf(y, [-u, -u, -0.5 * u]),  # VS (half triangle)
    ]
    res = np.empty(len(sigmas))
    for j, v in enumerate(sigmas):
        agg = np.zeros_like(y)
        for mi, mo in zip(mf_in, mf_out, strict=True):
            agg = np.fmax(agg, np.fmin(skfuzzy.interp_membership(xin, mi, v), mo))
        res[j] = skfuzzy.defuzz(y, agg, "centroid")
    return res


def sample_points(s: float) -> np.ndarray:
    """>= 1000 points over 1.25x the input universe, with the MF breakpoints and random ones."""
    rng = np.random.default_rng(12345)
    breaks = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    pts = np.concatenate(
        (
            np.linspace(-1.25, 1.25, 1001),
            breaks,
            breaks + 1e-9,
            breaks - 1e-9,
            rng.uniform(-1.25, 1.25, 200),
        )
    )
    return s * pts


@pytest.fixture(scope="module", params=PAIRS, ids=lambda p: f"s{p[0]}-u{p[1]}")
def case(request: pytest.FixtureRequest) -> tuple[FuzzyMap, np.ndarray, np.ndarray]:
    s, u = request.param
    sig = sample_points(s)
    return FuzzyMap(FuzzyParams(sigma_max=s, u_max=u)), sig, oracle(sig, s, u)


def test_call_matches_oracle(case: tuple[FuzzyMap, np.ndarray, np.ndarray]) -> None:
    fm, sig, ref = case
    got = np.array([fm(float(v)) for v in sig])
    tol = 1e-4 * 2.0 * fm.params.u_max
    assert np.max(np.abs(got - ref)) <= tol


def test_evaluate_and_exact_match_oracle(case: tuple[FuzzyMap, np.ndarray, np.ndarray]) -> None:
    fm, sig, ref = case
    tol = 1e-4 * 2.0 * fm.params.u_max
    assert np.max(np.abs(fm.evaluate(sig) - ref)) <= tol
    # The direct centroid is only limited by the oracle's output discretisation.
    assert np.max(np.abs(fm.exact(sig) - ref)) <= 1e-5 * fm.params.u_max


def test_sampled_mode_equals_skfuzzy_on_same_grid() -> None:
    s, u = PAIRS[0]
    fm = FuzzyMap(FuzzyParams(sigma_max=s, u_max=u, n_out=101))
    sig = sample_points(s)[::10]
    assert np.max(np.abs(fm.exact(sig) - oracle(sig, s, u, n_out=101))) <= 1e-12 * u


def test_table_interpolation_error_is_small() -> None:
    s, u = PAIRS[0]
    fm = FuzzyMap(FuzzyParams(sigma_max=s, u_max=u))
    sig = np.linspace(-1.1 * s, 1.1 * s, 20_003)
    assert np.max(np.abs(fm.evaluate(sig) - fm.exact(sig))) <= 3e-6 * u
    assert np.isin([-s, -0.5 * s, 0.0, 0.5 * s, s], fm.table_sigma).all()
    assert fm.table_sigma.size == fm.table_u.size == fm.params.n_table


@pytest.mark.parametrize(("s", "u"), PAIRS)
def test_call_equals_evaluate(s: float, u: float) -> None:
    fm = FuzzyMap(FuzzyParams(s, u))
    sig = np.linspace(-1.5 * s, 1.5 * s, 3001)
    got = np.array([fm(float(v)) for v in sig])
    np.testing.assert_allclose(got, fm.evaluate(sig), rtol=0, atol=1e-12 * u)
    grid = sig[:3000].reshape(3, 1000)
    assert fm.evaluate(grid).shape == grid.shape == fm.exact(grid).shape


@pytest.mark.parametrize(("s", "u"), PAIRS)
def test_odd_zero_and_monotone(s: float, u: float) -> None:
    fm = FuzzyMap(FuzzyParams(s, u))
    sig = np.linspace(0.0, 1.5 * s, 4001)
    pos = np.array([fm(float(v)) for v in sig])
    neg = np.array([fm(float(-v)) for v in sig])
    assert np.array_equal(neg, -pos)  # exactly odd
    assert np.array_equal(fm.evaluate(-sig), -fm.evaluate(sig))
    np.testing.assert_allclose(fm.exact(-sig), -fm.exact(sig), rtol=0, atol=1e-12 * u)
    assert fm(0.0) == 0.0 and fm(-0.0) == 0.0 and fm.exact(np.array([0.0]))[0] == 0.0
    full = np.concatenate((neg[::-1], pos))
    assert np.all(np.diff(full) <= 1e-12 * u)  # non-increasing (up to rounding)
    assert np.all(np.diff(fm.table_u) < 0.0)  # strictly decreasing inside the universe


@pytest.mark.parametrize(("s", "u"), PAIRS)
def test_sign_convention(s: float, u: float) -> None:
    fm = FuzzyMap(FuzzyParams(s, u))
    for v in (1e-9 * s, 0.01 * s, 0.3 * s, 0.5 * s, 0.99 * s, 3.0 * s):
        assert fm(-v) > 0.0 > fm(v)  # sigma < 0 -> VB side (positive correction)
        assert fm.exact(np.array([-v]))[0] > 0.0


@pytest.mark.parametrize(("s", "u"), PAIRS)
def test_saturation(s: float, u: float) -> None:
    fm = FuzzyMap(FuzzyParams(s, u))
    assert fm.saturation == pytest.approx(5.0 / 6.0 * u, rel=1e-12)
    assert fm.saturation < u  # centroid never reaches the universe bound
    beyond = np.array([s, 1.01 * s, 1.5 * s, 2.9 * s])
    np.testing.assert_allclose(oracle(beyond, s, u), -fm.saturation, rtol=1e-9)
    for v in (*beyond, 1e6 * s, math.inf):
        assert fm(v) == -fm.saturation and fm(-v) == fm.saturation
    np.testing.assert_allclose(fm.exact(-beyond), fm.saturation, rtol=1e-12)
    np.testing.assert_array_equal(fm.evaluate(-beyond), fm.saturation)
    assert np.max(np.abs(fm.evaluate(np.linspace(-5 * s, 5 * s, 999)))) <= fm.saturation


@pytest.mark.parametrize(("s", "u"), PAIRS)
def test_gain_at_zero(s: float, u: float) -> None:
    fm = FuzzyMap(FuzzyParams(s, u))
    assert fm.gain_at_zero == pytest.approx(-1.5 * u / s, rel=1e-8)
    # Central difference of a very finely sampled oracle; U is odd with a |sigma|-type second
    # order term, so the difference error is O(h) and one Richardson step removes it.
    h = 1e-3 * s
    o = oracle(np.array([-2 * h, -h, h, 2 * h]), s, u, n_out=20001)
    d1 = (o[2] - o[1]) / (2 * h)
    d2 = (o[3] - o[0]) / (4 * h)
    assert d1 == pytest.approx(fm.gain_at_zero, rel=5e-3)
    assert 2 * d1 - d2 == pytest.approx(fm.gain_at_zero, rel=1e-4)


def test_sampled_mode_properties() -> None:
    fm = FuzzyMap(FuzzyParams(2.0, 24.0, n_out=101))
    assert fm.saturation == pytest.approx(20.0, rel=1e-12)
    assert fm.gain_at_zero == pytest.approx(-1.48 * 24.0 / 2.0, rel=1e-6)


def test_scalar_path_is_pure_python() -> None:
    fm = FuzzyMap(FuzzyParams(2.0, 24.0))
    for v in (-3.0, -1.0, -0.123, 0.0, 0.4567, 1.0, 2.0, 7.0):
        assert type(fm(v)) is float
    assert math.isnan(fm(math.nan)) and math.isnan(fm.evaluate([math.nan])[0])


def test_module_imports_no_ros() -> None:
    tree = ast.parse(Path(fuzzy.__file__).read_text())
    mods = {
        a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names
    }
    mods |= {
        n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module
    }
    assert mods <= {"__future__", "math", "dataclasses", "numbers", "numpy"}


def test_params_coerced_and_frozen() -> None:
    p = FuzzyParams(sigma_max=2, u_max=np.float64(24.0))
    assert type(p.sigma_max) is float and type(p.u_max) is float
    assert (p.n_table, p.n_out) == (2001, None)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.u_max = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("sigma_max", 0.0),
        ("sigma_max", -1.0),
        ("sigma_max", math.nan),
        ("sigma_max", math.inf),
        ("sigma_max", "2"),
        ("sigma_max", True),
        ("u_max", 0),
        ("u_max", -24.0),
        ("u_max", math.nan),
        ("u_max", None),
        ("n_table", 4),
        ("n_table", 2000),
        ("n_table", 2001.0),
        ("n_table", True),
        ("n_out", 2),
        ("n_out", 101.0),
        ("n_out", False),
    ],
)
def test_validation_names_field_value_and_rule(field: str, value: object) -> None:
    kwargs: dict[str, object] = {"sigma_max": 2.0, "u_max": 24.0, field: value}
    with pytest.raises(FuzzyParamError) as exc:
        FuzzyParams(**kwargs)  # type: ignore[arg-type]
    msg = str(exc.value)
    assert isinstance(exc.value, ValueError)
    assert f"FuzzyParams.{field} = {value!r}" in msg and "must be" in msg
