"""Whole-or-nothing file writing: every file goes to a temporary name, then is renamed."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd

__all__ = ["write_csv", "write_json", "write_text", "save_figure"]


def _atomic(path: Path, write) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text(path: Path, text: str) -> Path:
    """Write text whole or not at all."""
    return _atomic(path, lambda p: p.write_text(text))


def write_json(path: Path, obj: Any) -> Path:
    """Write JSON whole or not at all."""
    return write_text(path, json.dumps(obj, indent=2, default=str) + "\n")


def write_csv(path: Path, df: pd.DataFrame, units: dict[str, str] | None = None) -> Path:
    """Write a table as CSV whole or not at all, with its column units in `<path>.units.json`."""
    out = _atomic(path, lambda p: df.to_csv(p, index=False, float_format="%.10g"))
    if units is not None:
        write_json(Path(str(path) + ".units.json"), {c: units.get(c, "") for c in df.columns})
    return out


def save_figure(fig, path: Path, **kwargs) -> Path:
    """Save a matplotlib figure whole or not at all (format from the suffix)."""
    fmt = Path(path).suffix.lstrip(".") or "png"
    return _atomic(path, lambda p: fig.savefig(p, format=fmt, **kwargs))
