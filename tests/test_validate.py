"""The one validation rule set (epw_core.validate) and the one error base (EpwError)."""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import math
import pkgutil
from pathlib import Path

import numpy as np
import pytest

from epw_bag.errors import BagError
from epw_core import validate as v
from epw_core.errors import EpwError

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent.name for p in ROOT.glob("epw_*/__init__.py"))

NOT_EPW_ERRORS = {
    "NetnsError": "a RuntimeError: an `ip` command failed (privileges, kernel), not bad input",
    "_UnsupportedError": "private signal of codec.py (no fast path: fall back), never raised out",
    "FuzzyParamError": "test_fuzzy pins fuzzy.py's imports to the standard library and numpy, "
                       "so it cannot import epw_core.errors; its checks are the same rule",
}
"""Exception classes of the project that are deliberately not EpwError subclasses, and why."""


class CustomError(EpwError):
    pass


# --- the rules ----------------------------------------------------------------------------


@pytest.mark.parametrize("value", [True, False])
def test_a_bool_is_not_a_number_nor_an_integer(value: bool) -> None:
    assert not v.is_real(value) and not v.is_number(value) and not v.is_integer(value)
    assert not v.in_range(value)
    for check in (v.number, v.positive, v.non_negative, v.integer):
        with pytest.raises(EpwError, match=f"x={value!r}: must be "):
            check("x", value)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, np.float64("nan"), 10**400])
def test_nan_inf_and_ints_beyond_float_are_refused(value: object) -> None:
    assert not v.is_number(value) and not v.in_range(value)
    with pytest.raises(EpwError, match="must be a finite number"):
        v.number("x", value)
    with pytest.raises(EpwError, match="must be a finite number > 0"):
        v.positive("x", value)


@pytest.mark.parametrize("value", ["1.5", None, [1.0], 1 + 0j])
def test_other_types_are_not_numbers(value: object) -> None:
    assert not v.is_real(value) and not v.is_number(value)
    with pytest.raises(EpwError, match=r"must be a finite number >= 0$"):
        v.non_negative("x", value)


def test_numbers_come_back_as_float_and_integers_as_int() -> None:
    for value in (3, 2.5, np.float32(0.5), np.int64(7), np.float64(1e300)):
        out = v.number("x", value)
        assert type(out) is float and out == float(value)
    assert v.is_real(math.nan) and not v.is_number(math.nan)
    out = v.integer("n", np.int64(3), lo=1)
    assert type(out) is int and out == 3
    assert v.integer("n", 10**400) == 10**400  # an integer needs no float value


@pytest.mark.parametrize("value", [2.0, np.float64(2.0), "2"])
def test_an_integer_is_not_a_float(value: object) -> None:
    assert not v.is_integer(value)
    with pytest.raises(EpwError, match=r"must be an integer >= 1$"):
        v.integer("n", value, lo=1)


def test_closed_and_open_ends() -> None:
    assert v.number("x", 0, lo=0.0) == 0.0
    assert v.number("x", 10, hi=10.0) == 10.0
    with pytest.raises(EpwError, match=r"^x=0: must be a finite number > 0$"):
        v.positive("x", 0)
    with pytest.raises(EpwError, match=r"^x=-1e-300: must be a finite number >= 0 s$"):
        v.non_negative("x", -1e-300, unit="s")
    with pytest.raises(EpwError, match=r"^x=10: must be a finite number in \[0, 10\) s$"):
        v.number("x", 10, lo=0.0, hi=10.0, hi_open=True, unit="s")
    with pytest.raises(EpwError, match=r"^x=0.0: must be a finite number in \(0, 1\]$"):
        v.number("x", 0.0, lo=0.0, hi=1.0, lo_open=True)
    with pytest.raises(EpwError, match=r"^x=2: must be a finite number < 1.5 rad$"):
        v.number("x", 2, hi=1.5, hi_open=True, unit="rad")
    with pytest.raises(EpwError, match=r"^x=nan: must be a finite number \(m\)$"):
        v.number("x", math.nan, unit="m")
    assert v.in_range(0.5, 0.0, 1.0, lo_open=True, hi_open=True)
    assert not v.in_range(1.0, 0.0, 1.0, hi_open=True) and v.in_range(1.0, 0.0, 1.0)
    assert not v.in_range(0.0, 0.0, lo_open=True) and v.in_range(0.0, 0.0)
    with pytest.raises(EpwError, match=r"^n=256: must be an integer in \[0, 255\]$"):
        v.integer("n", 256, lo=0, hi=255)
    assert v.integer("n", 255, lo=0, hi=255) == 255


def test_choice() -> None:
    assert v.choice("kind", "smc", ("fsmc", "smc")) == "smc"
    with pytest.raises(EpwError, match=r"^kind='pid': must be one of fsmc, smc$"):
        v.choice("kind", "pid", ("fsmc", "smc"))
    assert v.choice("n", 1, (0, 1)) == 1
    with pytest.raises(EpwError, match="must be one of 0, 1"):
        v.choice("n", True, (0, 1))
    assert v.choice("flag", True, (True, False)) is True


def test_the_callers_error_class_is_raised() -> None:
    with pytest.raises(CustomError) as info:
        v.positive("brake.torque", -1.0, unit="N*m", error=CustomError)
    assert isinstance(info.value, ValueError)
    assert str(info.value) == "brake.torque=-1.0: must be a finite number > 0 N*m"


# --- one error base -----------------------------------------------------------------------


def _project_modules() -> list[object]:
    mods = []
    for name in PACKAGES:
        pkg = importlib.import_module(name)
        mods.append(pkg)
        for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{name}."):
            if info.name.rsplit(".", 1)[-1] != "__main__":  # importing it would run the node
                mods.append(importlib.import_module(info.name))
    return mods


def test_every_project_exception_is_an_epw_error() -> None:
    found: dict[str, type] = {}
    for mod in _project_modules():
        for obj in vars(mod).values():
            if (inspect.isclass(obj) and issubclass(obj, BaseException)
                    and obj.__module__ == mod.__name__):
                found[f"{mod.__name__}.{obj.__qualname__}"] = obj
    names = {cls.__name__ for cls in found.values()}
    # the walk reaches every layer: interface, storage, runtime, cores, composition, command lines
    assert {"ContractError", "BagError", "StartupError", "ParameterError", "TrajectoryError",
            "ControllerError", "ScenarioError", "UsageError"} <= names
    stray = sorted(q for q, cls in found.items()
                   if not issubclass(cls, EpwError) and cls.__name__ not in NOT_EPW_ERRORS)
    assert stray == [], f"not EpwError subclasses (nor listed in NOT_EPW_ERRORS): {stray}"
    assert issubclass(BagError, ValueError)
