"""Property test of `drft simulate` through `main([...])`: any invalid value of any option is refused
with exit code 2 and one stderr line naming that option, before anything is integrated.

Default: 60 draws (a few seconds); `HYPOTHESIS_PROFILE=long`: 10,000.
"""

import math
import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import drft
from analysis.cli import main

_LONG = os.environ.get("HYPOTHESIS_PROFILE") == "long"
_SETTINGS = settings(
    max_examples=10_000 if _LONG else 60,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

_nonfinite = st.sampled_from([math.nan, math.inf, -math.inf])


def _below(x: float, inclusive: bool = True):
    """Finite floats below x (x itself when `inclusive`), or non-finite ones."""
    return st.one_of(
        _nonfinite, st.floats(max_value=x, exclude_max=not inclusive, allow_nan=False, allow_infinity=False)
    )


_positive_only = _below(0.0)  # <= 0 or non-finite: refused where > 0 is required
_nonnegative_only = _below(0.0, inclusive=False)  # < 0 or non-finite
_angle = st.one_of(_nonfinite, _below(0.0), st.floats(min_value=90.0, exclude_min=True, allow_infinity=False))
_unit = st.one_of(_nonfinite, _below(0.0), st.floats(min_value=1.0, allow_infinity=False))
_huge = st.floats(min_value=1e155, max_value=1.7e308)  # finite, but pi r^2 or the mass overflows

#: option -> (strategy of invalid values, text that names it in the error)
INVALID = {
    "--speed": (_positive_only, "--speed = "),
    "--froude": (_positive_only, "--froude = "),
    "--angle": (_angle, "--angle = "),
    "--radius": (st.one_of(_positive_only, _huge), "--radius = "),
    "--density": (_positive_only, "--density = "),
    "--packing": (_unit, "--packing = "),
    "--lam": (_nonnegative_only, "--lam = "),
    "--zeta": (_nonnegative_only, "--zeta = "),
    "--cohesion": (_nonnegative_only, "--cohesion = "),
    "--bond": (
        st.one_of(
            st.sampled_from([math.nan, -math.inf]),
            st.floats(max_value=0.0, allow_nan=False, allow_infinity=False),
        ),
        "--bond = ",
    ),
    "--dt": (_positive_only, "--dt = "),
    "--gravity": (_positive_only, "--gravity = "),
}


@pytest.fixture
def no_integration(monkeypatch):
    import drft._simulate

    def boom(*a, **k):
        raise AssertionError("integrated before refusing the input")

    # drft.simulate checks its arguments, then builds its solver: fail there.
    monkeypatch.setattr(drft._simulate, "solver_for", boom)


def _argv(option: str, value: float, speed_option: str) -> list[str]:
    argv = ["simulate", "--angle", "30"] if option != "--angle" else ["simulate"]
    if option not in ("--speed", "--froude"):
        argv += [speed_option, "1.5"]
    return [*argv, f"{option}={value!r}"]  # "--x=-inf": a value, not an option


@_SETTINGS
@given(
    data=st.data(),
    option=st.sampled_from(sorted(INVALID)),
    speed_option=st.sampled_from(["--speed", "--froude"]),
)
def test_invalid_value_is_one_line_naming_the_option(data, option, speed_option, capsys, no_integration):
    strategy, needle = INVALID[option]
    value = data.draw(strategy, label=option)
    assert main(_argv(option, value, speed_option)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("drft: error: ") and needle in err and "accepted:" in err


@_SETTINGS
@given(
    option=st.sampled_from(sorted(INVALID)),
    text=st.text(alphabet=st.characters(codec="ascii", exclude_categories=["Cc"]), min_size=1, max_size=12),
)
def test_text_that_is_no_number_is_refused_by_the_parser(option, text, capsys, no_integration):
    try:
        float(text)
    except ValueError:
        pass
    else:
        return  # a number: the other test's business
    if option == "--gravity" and text.strip().lower() in drft.GRAVITY:
        return
    argv = (
        ["simulate", "--angle", "30", "--speed", "1"]
        if option not in ("--angle", "--speed")
        else ["simulate"]
    )
    argv += ["--speed", "1"] if option == "--angle" else ["--angle", "30"] if option == "--speed" else []
    assert main([*argv, f"{option}={text}"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert option in err
