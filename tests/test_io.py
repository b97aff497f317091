"""analysis._io: strict JSON, file modes, units-file order, output-path checks, the table reader."""

import json
import math
import os
import stat
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import drft
from analysis import _io
from analysis._io import (
    Column,
    Schema,
    check_output_path,
    json_text,
    read_table,
    validate_frame,
    write_csv,
    write_json,
    write_text,
)


def _strict(text: str):
    def refuse(token):
        raise ValueError(f"non-standard JSON token {token}")

    return json.loads(text, parse_constant=refuse)


# ----------------------------------------------------------------------------- JSON


def test_json_text_writes_non_finite_as_null():
    obj = {
        "nan": float("nan"),
        "inf": np.float64(np.inf),
        "neg": np.float32(-np.inf),
        "arr": np.array([1.0, np.nan]),
        "nested": [{"t": (np.inf, 2)}],
        "ok": 1.5,
    }
    assert _strict(json_text(obj)) == {
        "nan": None,
        "inf": None,
        "neg": None,
        "arr": [1.0, None],
        "nested": [{"t": [None, 2]}],
        "ok": 1.5,
    }


def test_json_text_numpy_paths_and_keys():
    obj = {
        np.int64(3): np.bool_(True),
        "i": np.int32(7),
        "f": np.float32(0.5),
        "p": Path("/a/b"),
        float("nan"): pd.NA,
        "df": pd.DataFrame({"x": [1.0, np.nan]}),
    }
    assert _strict(json_text(obj, sort_keys=True)) == {
        "3": True,
        "i": 7,
        "f": 0.5,
        "p": "/a/b",
        "nan": None,
        "df": [{"x": 1.0}, {"x": None}],
    }
    assert type(_strict(json_text({"i": np.int64(2)}))["i"]) is int


def test_json_text_ignores_allow_nan_and_keeps_default():
    class Thing:
        def __str__(self):
            return "thing"

    assert json_text([float("nan")], allow_nan=True) == "[null]"
    assert json_text(Thing()) == '"thing"'
    assert json_text(Thing(), default=lambda o: [math.inf]) == "[null]"


def test_write_json_is_strict(tmp_path):
    p = write_json(tmp_path / "a.json", {"x": math.nan, "y": [math.inf, 1]})
    assert _strict(p.read_text()) == {"x": None, "y": [None, 1]}


# ----------------------------------------------------------------------------- modes, ordering


@pytest.fixture
def umask():
    def set_mask(mask):
        previous.append(os.umask(mask))

    previous: list[int] = []
    yield set_mask
    if previous:
        os.umask(previous[0])


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_new_files_get_the_mode_open_would_give(tmp_path, umask, mask):
    umask(mask)
    df = pd.DataFrame({"a": [1.0]})
    for p in (
        write_text(tmp_path / "t.txt", "x"),
        write_json(tmp_path / "j.json", {}),
        write_csv(tmp_path / "c.csv", df, {"a": "m"}),
        Path(str(tmp_path / "c.csv") + ".units.json"),
    ):
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask, p


def test_an_existing_file_keeps_its_mode(tmp_path, umask):
    umask(0o022)
    p = tmp_path / "t.txt"
    p.write_text("old")
    p.chmod(0o640)
    write_text(p, "new")
    assert p.read_text() == "new" and stat.S_IMODE(p.stat().st_mode) == 0o640


def test_units_file_is_renamed_before_the_csv(tmp_path, monkeypatch):
    order = []
    real = os.replace

    def spy(src, dst):
        order.append(Path(dst).name)
        real(src, dst)

    monkeypatch.setattr(_io.os, "replace", spy)
    write_csv(tmp_path / "t.csv", pd.DataFrame({"a": [1.0], "b": [2.0]}), {"a": "m"})
    assert order == ["t.csv.units.json", "t.csv"]
    assert json.loads((tmp_path / "t.csv.units.json").read_text()) == {"a": "m", "b": ""}


def test_a_failed_csv_leaves_no_units_file_and_no_temporaries(tmp_path):
    class Boom:
        def __str__(self):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        write_csv(tmp_path / "t.csv", pd.DataFrame({"a": [Boom()]}), {"a": "m"})
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- output paths


def test_check_output_path_accepts_new_and_existing(tmp_path):
    (tmp_path / "f.csv").write_text("x")
    assert check_output_path(tmp_path / "f.csv") == tmp_path / "f.csv"
    assert check_output_path(tmp_path / "new" / "deeper" / "f.csv") == tmp_path / "new" / "deeper" / "f.csv"
    assert check_output_path(tmp_path, directory=True) == tmp_path
    assert check_output_path(str(tmp_path / "newdir"), directory=True) == tmp_path / "newdir"


@pytest.mark.parametrize(
    ("target", "kw", "accepted"),
    [
        ("dir", {}, "a file path (this is an existing folder)"),
        ("file", {"directory": True}, "a folder (this is an existing file)"),
        ("file/x.csv", {}, "is a file)"),
        ("file/sub/x.csv", {}, "is a file)"),
        ("file/sub", {"directory": True}, "is a file)"),
        ("file", {"exists_ok": False}, "does not exist yet"),
        ("dir", {"directory": True, "exists_ok": False}, "does not exist yet"),
    ],
)
def test_check_output_path_refusals(tmp_path, target, kw, accepted):
    (tmp_path / "dir").mkdir()
    (tmp_path / "file").write_text("x")
    with pytest.raises(drft.ParameterError) as err:
        check_output_path(tmp_path / target, parameter="--out", **kw)
    msg = str(err.value)
    assert msg.startswith(f"--out = {str(tmp_path / target)!r} is invalid; accepted: ") and accepted in msg
    assert err.value.name == "--out"


def test_check_output_path_unwritable_parent(tmp_path, monkeypatch):
    monkeypatch.setattr(_io.os, "access", lambda p, mode: Path(p) != tmp_path)
    with pytest.raises(drft.ParameterError, match="is not writable"):
        check_output_path(tmp_path / "a" / "b.csv")
    with pytest.raises(drft.ParameterError, match="is not writable"):
        check_output_path(tmp_path, directory=True)
    assert check_output_path(tmp_path.parent / "elsewhere.csv")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_check_output_path_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(drft.ParameterError, match="not writable"):
            check_output_path(ro / "x.csv")
    finally:
        ro.chmod(0o700)


# ----------------------------------------------------------------------------- the reader

SCHEMA = Schema(
    "test",
    (
        Column("id", "text"),
        Column("v", unit="m/s", lo=0.0, lo_open=True),
        Column("kind", "category", choices=("a", "b")),
        Column("n", "integer", lo=0.0, required=False),
        Column("opt", missing_ok=True, required=False),
        Column("b", lo=0.0, lo_open=True, inf_ok=True, required=False),
    ),
    key="id",
    unique=("id",),
)


def _read(tmp_path, text: str | bytes):
    p = tmp_path / "t.csv"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return read_table(p, SCHEMA, parameter="--in")


def test_read_table_valid(tmp_path):
    df = _read(tmp_path, "id,v,kind,n,opt,b,extra,label\nx,1.5,a,3,,inf,2.5,hi\nNA,2,b,4,nan,1,3,there\n")
    assert df["v"].tolist() == [1.5, 2.0] and df["n"].dtype == np.int64 and df["n"].tolist() == [3, 4]
    assert np.isnan(df["opt"]).all() and df["b"].tolist() == [math.inf, 1.0]
    assert df["extra"].dtype == float and df["label"].tolist() == ["hi", "there"]
    assert df["id"].tolist() == ["x", "NA"] and df["kind"].tolist() == ["a", "b"]  # "NA" is text here


def test_read_table_tolerates_bom_crlf_blank_lines_and_spaces(tmp_path):
    df = _read(tmp_path, "\ufeffid, v ,kind\r\n\r\nx, 1 ,a\r\n\r\n")
    assert df["v"].tolist() == [1.0] and list(df.columns) == ["id", "v", "kind"]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "--in ({p}) = 'an empty file' is invalid"),
        ("  \n\n", "--in ({p}) = 'an empty file' is invalid"),
        (
            '"',
            "--in ({p}) = 'no header row' is invalid",
        ),  # found by Hypothesis: a lone quote is one blank field
        ("id,v,kind\n", "--in ({p}) = 'a header and no rows' is invalid"),
        ("id,speed\nx,1\n", "--in ({p}) = 'missing column(s) v, kind' is invalid"),
        ("id,v,v,kind\nx,1,1,a\n", "--in ({p}) = 'repeated column(s) v' is invalid"),
        ("id,,kind\nx,1,a\n", "an empty name in the header (column 2)"),
        (
            "id,v,kind\nx,1,a\ny,1,a,9\n",
            "--in ({p}), line 3 = '4 fields' is invalid; accepted: 3 fields, as in the header",
        ),
        ("id,v,kind\nx,1\n", "--in ({p}), line 2 = '2 fields' is invalid"),
        (
            "id,v,kind\nx,1,a\ny,nan,a\n",
            "--in ({p}), row 2 (id 'y'), column 'v' = 'nan' is invalid; accepted: a finite number > 0 m/s",
        ),
        ("id,v,kind\nx,inf,a\n", "row 1 (id 'x'), column 'v' = 'inf' is invalid"),
        ("id,v,kind\nx,,a\n", "row 1 (id 'x'), column 'v' = '' is invalid"),
        ("id,v,kind\nx,fast,a\n", "row 1 (id 'x'), column 'v' = 'fast' is invalid"),
        (
            "id,v,kind\nx,0,a\n",
            "row 1 (id 'x'), column 'v' = '0' is invalid; accepted: a finite number > 0 m/s",
        ),
        (
            "id,v,kind\nx,1,banana\n",
            "row 1 (id 'x'), column 'kind' = 'banana' is invalid; accepted: one of a, b",
        ),
        ("id,v,kind\nx,1,\n", "row 1 (id 'x'), column 'kind' = '' is invalid"),
        ("id,v,kind\n,1,a\n", "row 1, column 'id' = '' is invalid; accepted: non-empty text"),
        (
            "id,v,kind\nx,1,a\nx,2,b\n",
            "row 2, column 'id' = 'x' is invalid; accepted: a value not used in any earlier row",
        ),
        ("id,v,kind,n\nx,1,a,1.5\n", "column 'n' = '1.5' is invalid; accepted: an integer >= 0"),
        ("id,v,kind,n\nx,1,a,1e300\n", "column 'n' = '1e300' is invalid; accepted: an integer >= 0"),
        ("id,v,kind,opt\nx,1,a,abc\n", "column 'opt' = 'abc' is invalid; accepted: a finite number or empty"),
        ("id,v,kind,b\nx,1,a,-inf\n", "column 'b' = '-inf' is invalid; accepted: a number > 0 (inf allowed)"),
        ('id,v,kind\n"x,1,a\n', "line"),  # an unterminated quote swallows the rest: too few fields
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00", "--in ({p}) = 'binary content (a NUL byte)' is invalid"),
        (
            "id,v\n\xe9,1\n".encode("latin-1"),
            "--in ({p}) = 'bytes that are not UTF-8 text (at byte 5)' is invalid",
        ),
    ],
)
def test_read_table_refusals_name_row_and_column(tmp_path, text, message):
    with pytest.raises(drft.ParameterError) as err:
        _read(tmp_path, text)
    assert message.format(p=tmp_path / "t.csv") in str(err.value)
    assert err.value.name.startswith("--in")


def test_the_first_bad_row_is_named_whatever_its_column(tmp_path):
    with pytest.raises(drft.ParameterError, match=r"row 2 \(id 'y'\), column 'kind'"):
        _read(tmp_path, "id,v,kind\nx,1,a\ny,1,c\nz,nan,a\n")


def test_read_table_missing_file_and_folder(tmp_path):
    with pytest.raises(drft.ParameterError, match="accepted: an existing CSV file") as err:
        read_table(tmp_path / "nope.csv", SCHEMA, parameter="FILE")
    assert "nope.csv" in str(err.value)
    with pytest.raises(drft.ParameterError, match=r"a CSV file \(this is a folder\)"):
        read_table(tmp_path, SCHEMA, parameter="FILE")


def test_validate_frame_reports_frames_too():
    df = pd.DataFrame({"id": ["x", "y"], "v": [1.0, np.nan], "kind": ["a", "b"]}, index=[10, 20])
    with pytest.raises(drft.ParameterError) as err:
        validate_frame(df, SCHEMA, parameter="runs")
    assert str(err.value) == (
        "runs, row 2 (id 'y'), column 'v' = nan is invalid; accepted: a finite number > 0 m/s"
    )
    good = validate_frame(df.fillna(2.0), SCHEMA, parameter="runs")
    assert list(good.index) == [10, 20] and good["v"].tolist() == [1.0, 2.0]
    with pytest.raises(drft.ParameterError, match="runs = 'no rows'"):
        validate_frame(df.iloc[:0], SCHEMA, parameter="runs")
    with pytest.raises(drft.ParameterError, match="column 'v' = True"):
        validate_frame(df.assign(v=[True, False]), SCHEMA, parameter="runs")
