"""Sidecar validation, atomic write, and the policy for implausible values."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from threedarm_gui.storage import (
    SessionFormatError,
    read_sidecar,
    sidecar_path,
    validate_sidecar,
    write_sidecar,
)


def test_missing_sidecar_is_empty(tmp_path: Path) -> None:
    assert read_sidecar(tmp_path / "none.csv") == {}
    assert sidecar_path(tmp_path / "a.csv") == tmp_path / "a.json"


def test_write_then_read(tmp_path: Path) -> None:
    meta = {"side": "right", "upper_length_m": 0.3, "lower_length_m": 0.35, "subject": "S01"}
    path = write_sidecar(tmp_path / "a.csv", meta)
    assert path == tmp_path / "a.json" and not (tmp_path / "a.json.tmp").exists()
    back = read_sidecar(tmp_path / "a.csv")
    assert back == {"format": "threedarm-session/1", **meta}


@pytest.mark.parametrize(
    ("meta", "message"),
    [
        ({"format": "threedarm-session/2"}, "not supported"),
        ({"side": "both"}, "'right' or 'left'"),
        ({"upper_length_m": -0.3}, "positive"),
        ({"upper_length_m": 0.0}, "positive"),
        ({"lower_length_m": "30cm"}, "not a number"),
        ({"lower_length_m": True}, "not a number"),
        ({"upper_length_m": 30}, "centimetres or millimetres"),
        ({"upper_length_m": 0.01}, "not a plausible"),
        ({"sensors": "upper"}, "list of names"),
    ],
)
def test_refused_values(tmp_path: Path, meta: dict[str, object], message: str) -> None:
    with pytest.raises(SessionFormatError, match=message) as info:
        validate_sidecar(meta, tmp_path / "m.json")
    assert str(info.value).startswith("m.json: ")
    with pytest.raises(SessionFormatError):
        write_sidecar(tmp_path / "m.csv", meta)
    assert not (tmp_path / "m.json").exists()


def test_implausible_but_possible_lengths_warn(tmp_path: Path) -> None:
    (tmp_path / "k.json").write_text(json.dumps({"upper_length_m": 0.08, "lower_length_m": 0.3}))
    warnings: list[str] = []
    assert read_sidecar(tmp_path / "k.csv", warnings)["upper_length_m"] == 0.08
    assert warnings == ["k.json: upper_length_m = 0.08 m is outside the usual 0.1–0.6 m"]


def test_not_an_object(tmp_path: Path) -> None:
    (tmp_path / "l.json").write_text("[1, 2]")
    with pytest.raises(SessionFormatError, match="JSON object"):
        read_sidecar(tmp_path / "l.csv")


def test_failed_write_keeps_the_old_sidecar(tmp_path: Path) -> None:
    write_sidecar(tmp_path / "o.csv", {"side": "left"})
    with pytest.raises(ValueError):  # NaN is not JSON: nothing may be half written
        write_sidecar(tmp_path / "o.csv", {"side": "left", "note": float("nan")})
    assert read_sidecar(tmp_path / "o.csv")["side"] == "left"
    assert not (tmp_path / "o.json.tmp").exists()
