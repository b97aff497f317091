"""Property-based tests (Hypothesis) of strict JSON, the table reader and whole-or-nothing writes.

The default profile (`properties`, 100 examples a test) runs in seconds; `HYPOTHESIS_PROFILE=long`
runs 10,000 examples a test.
"""

import csv
import io
import json
import math
import os
import tempfile
from pathlib import Path
from unittest import mock

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import drft
from analysis import _io
from analysis._io import json_text, read_table, write_csv, write_text
from analysis.fitting import PLATE_RUNS
from analysis.tables import SWEEP_SCHEMA

# No example database: it would leave a .hypothesis/ folder in the work tree.
_COMMON = {
    "database": None,
    "deadline": None,
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large],
}
settings.register_profile("properties", max_examples=100, **_COMMON)
settings.register_profile("long", max_examples=10_000, **_COMMON)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "properties"))


# ----------------------------------------------------------------------------- JSON


def _strict_loads(text: str):
    def refuse(token):
        raise ValueError(f"non-standard JSON token {token}")

    return json.loads(text, parse_constant=refuse)


_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(),
    st.text(max_size=8),
    st.floats().map(np.float64),
    st.floats(width=32).map(np.float32),
    st.integers(-(2**63), 2**63 - 1).map(np.int64),
    st.booleans().map(np.bool_),
    hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=2, max_side=3)),
    hnp.arrays(np.int32, hnp.array_shapes(max_dims=1, max_side=3)),
)
_objects = st.recursive(
    _scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.tuples(inner, inner),
        st.dictionaries(st.text(max_size=5), inner, max_size=4),
    ),
    max_leaves=20,
)


def _expected(obj):
    """What a strict reader should get back: finite values unchanged, non-finite ones None."""
    if isinstance(obj, dict):
        return {k: _expected(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_expected(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _expected(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


@given(_objects, st.sampled_from([None, 2]))
def test_json_text_parses_strictly_and_round_trips_finite_values(obj, indent):
    assert _strict_loads(json_text(obj, indent=indent)) == _expected(obj)


# ----------------------------------------------------------------------------- the table reader


def _csv_text(header, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\r\n")  # so that cells holding \r or \n are quoted
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def _read(data: bytes, schema, parameter="FILE"):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "t.csv"
        p.write_bytes(data)
        return read_table(p, schema, parameter=parameter)


def _read_or_refuse(data: bytes, schema):
    """The table, or None where it was refused; any other exception fails the test."""
    try:
        return _read(data, schema)
    except drft.ParameterError as exc:
        assert str(exc).startswith("FILE") and "\n" not in str(exc).strip()
        return None


_positive = st.floats(min_value=1e-6, max_value=1e6, allow_nan=False, allow_infinity=False)


@st.composite
def plate_runs(draw, min_rows=1):
    n = draw(st.integers(min_rows, 6))
    ids = draw(
        st.lists(st.text("abcdef0123456789-", min_size=1, max_size=8), min_size=n, max_size=n, unique=True)
    )
    speeds = draw(st.lists(_positive, min_size=n, max_size=n))
    heights = draw(st.lists(_positive, min_size=n, max_size=n))
    return ["run_id", "speed", "height"], [
        list(r) for r in zip(ids, map(repr, speeds), map(repr, heights), strict=True)
    ]


@given(plate_runs())
def test_valid_tables_are_accepted_with_their_values(table):
    header, rows = table
    df = _read(_csv_text(header, rows).encode(), PLATE_RUNS)
    assert df["run_id"].tolist() == [r[0] for r in rows]
    assert df["speed"].tolist() == [float(r[1]) for r in rows]
    assert df["height"].tolist() == [float(r[2]) for r in rows]


@given(st.binary(max_size=300))
def test_random_bytes_only_ever_give_parameter_errors(data):
    _read_or_refuse(data, PLATE_RUNS)
    _read_or_refuse(data, SWEEP_SCHEMA)


@given(plate_runs(), st.data())
def test_truncated_files_are_refused_or_still_valid(table, data):
    text = _csv_text(*table).encode()
    cut = data.draw(st.integers(0, len(text)))
    df = _read_or_refuse(text[:cut], PLATE_RUNS)
    if df is not None:  # a cut at a row end or inside a number can leave a valid table
        assert len(df) >= 1 and np.isfinite(df["speed"]).all() and (df["height"] > 0).all()


@given(plate_runs(), st.data())
def test_missing_columns_are_named(table, data):
    header, rows = table
    keep = data.draw(st.lists(st.sampled_from(header), unique=True, max_size=3))
    extra = data.draw(st.booleans())
    cols = [*keep, "extra"] if extra else keep
    sub_rows = [[r[header.index(c)] if c in header else "1" for c in cols] for r in rows]
    text = _csv_text(cols, sub_rows).encode() if cols else b"\n"
    missing = [c for c in header if c not in keep]
    if not missing:
        assert len(_read(text, PLATE_RUNS)) == len(rows)
    elif not cols:
        assert _read_or_refuse(text, PLATE_RUNS) is None
    else:
        with pytest.raises(drft.ParameterError) as err:
            _read(text, PLATE_RUNS)
        assert f"'missing column(s) {', '.join(missing)}'" in str(err.value)


def _number_ok(token: str) -> bool:
    try:
        x = float(token.strip())
    except ValueError:
        return False
    return math.isfinite(x) and x > 0


_bad_tokens = st.sampled_from(
    [
        "nan",
        "NaN",
        "inf",
        "-inf",
        "Infinity",
        "",
        " ",
        "abc",
        "1e999",
        "-1",
        "0",
        "True",
        "1,5",
        '"',
        "NA",
        "null",
    ]
)


@given(
    plate_runs(),
    st.data(),
    st.one_of(
        _bad_tokens, st.text(st.characters(exclude_categories=("Cs",), exclude_characters="\x00"), max_size=6)
    ),
)
def test_a_bad_cell_is_named_by_row_and_column(table, data, token):
    header, rows = table
    i = data.draw(st.integers(0, len(rows) - 1))
    column = data.draw(st.sampled_from(["speed", "height"]))
    rows[i][header.index(column)] = token
    text = _csv_text(header, rows).encode()
    if _number_ok(token):
        assert len(_read(text, PLATE_RUNS)) == len(rows)
        return
    with pytest.raises(drft.ParameterError) as err:
        _read(text, PLATE_RUNS)
    msg = str(err.value)
    assert f"row {i + 1} (run_id {rows[i][0]!r}), column {column!r} = {token!r} is invalid" in msg, msg


@given(
    st.data(),
    st.sampled_from(["outcome", "gravity", "speed", "angle_deg", "g"]),
    st.sampled_from(["banana", "", "nan", "-inf", "1e400", "x"]),
)
def test_sweep_tables_with_a_bad_cell(data, column, token):
    n = data.draw(st.integers(1, 5))
    header = ["g", "gravity", "speed", "froude", "angle_deg", "gamma_s", "outcome"]
    rows = [
        [
            "9.81",
            "earth",
            repr(data.draw(_positive)),
            "3.0",
            "40",
            "0",
            data.draw(st.sampled_from(drft.OUTCOMES)),
        ]
        for _ in range(n)
    ]
    i = data.draw(st.integers(0, n - 1))
    assume(not (column == "gravity" and token not in ("", " ")))  # any other text is a gravity's name
    rows[i][header.index(column)] = token
    with pytest.raises(drft.ParameterError) as err:
        _read(_csv_text(header, rows).encode(), SWEEP_SCHEMA, parameter="--from-csv")
    assert f"row {i + 1}, column {column!r} = {token!r} is invalid" in str(err.value)


# ----------------------------------------------------------------------------- whole-or-nothing writes


class _Boom:
    def __str__(self):
        raise RuntimeError("boom")


@given(
    st.text(max_size=50),
    st.lists(st.floats(allow_nan=False, width=32), min_size=1, max_size=8),
    st.one_of(st.none(), st.integers(0, 7)),
    st.booleans(),
)
def test_writes_leave_the_old_file_or_the_new_one(old, values, fail_at, fail_rename):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "t.csv"
        units = Path(str(p) + ".units.json")
        write_text(p, old)
        write_text(units, old)
        col = [float(v) for v in values]
        fail_at = None if fail_at is None or fail_at >= len(col) else fail_at
        df = pd.DataFrame({"a": pd.Series(col, dtype=object)})
        if fail_at is not None:
            df.loc[fail_at, "a"] = _Boom()
        new = df.to_csv(index=False, float_format="%.10g") if fail_at is None else None
        real = os.replace

        def replace(src, dst):  # the second rename (the CSV's) fails
            if fail_rename and Path(dst) == p:
                raise OSError("disk gone")
            real(src, dst)

        with mock.patch.object(_io.os, "replace", replace):
            try:
                write_csv(p, df, {"a": "m"})
            except (RuntimeError, OSError):
                pass
        old_b, new_b = old.encode(), new.encode() if new is not None else None
        assert p.read_bytes() in (old_b, new_b)
        assert units.read_bytes() in (old_b, (json_text({"a": "m"}, indent=2) + "\n").encode())
        if fail_at is not None:
            assert p.read_bytes() == old_b and units.read_bytes() == old_b  # nothing was renamed
        if fail_at is None and not fail_rename:
            assert p.read_bytes() == new_b
        assert sorted(x.name for x in Path(d).iterdir()) == ["t.csv", "t.csv.units.json"]  # no temporaries
