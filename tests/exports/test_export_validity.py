"""Exports say which rows were measured: a session with a forearm outage, exported to C3D
and OpenSense, carries ``threedarm process``'s validity column row for row (coasting in
the outage), read back by ezc3d and by OpenSim."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.cli_runner import threedarm
from tests.outage_session import write_forearm_outage_session
from threedarm_gui.core.validity import Validity

ezc3d = pytest.importorskip("ezc3d", reason="ezc3d (pip install ezc3d) is needed")
pytest.importorskip("opensim", reason="the opensim package (pip install opensim) is needed")

OUTAGE_S = (14.0, 17.0)  # the forearm sensor sends nothing


@pytest.fixture(scope="module")
def gap_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``g.csv``: 25 s of free movement without forearm samples in ``OUTAGE_S``,
    processed to ``out.csv``."""
    d = tmp_path_factory.mktemp("gap_exports")
    write_forearm_outage_session(d, OUTAGE_S, duration_s=25.0, seed=5)
    r = threedarm("process", "g.csv", "-o", "out.csv", "--min-valid", "0.5", cwd=d)
    assert r.returncode == 0, r.stderr
    assert "coasting:" in r.stderr
    return d


def test_the_c3d_file_has_a_validity_channel_equal_to_process(gap_dir: Path) -> None:
    r = threedarm("export", "--format", "c3d", "g.csv", "-o", "g.c3d", cwd=gap_dir)
    assert r.returncode == 0, r.stderr
    ours = pd.read_csv(gap_dir / "out.csv")
    f = ezc3d.c3d(str(gap_dir / "g.c3d"))
    labels = f["parameters"]["ANALOG"]["LABELS"]["value"]
    assert labels[-2:] == ["t", "validity"]
    k = labels.index("validity")
    assert f["parameters"]["ANALOG"]["UNITS"]["value"][k] == "code"
    names = f["parameters"]["THREEDARM"]["VALIDITY_LABELS"]["value"]
    assert names == ["ok", "calibration_doubtful", "reacquiring", "coasting", "outlier"]
    codes = f["data"]["analogs"][0][k]
    np.testing.assert_array_equal(codes, ours["validity"].to_numpy())
    t = ours["t"].to_numpy()
    inside = (t > OUTAGE_S[0] + 0.3) & (t < OUTAGE_S[1] - 0.1)
    assert np.all(codes[inside] == Validity.COASTING)
    assert np.all(codes[(t > 11.0) & (t < OUTAGE_S[0] - 0.1)] == Validity.OK)


VALIDITY_SCRIPT = """
import sys
import opensim as osim
table = osim.TimeSeriesTable("g_validity.sto")
col = table.getDependentColumn("validity")
print(table.getNumRows(), " ".join(str(int(col[i])) for i in range(table.getNumRows())))
"""


def test_the_opensense_folder_has_a_validity_table_opensim_reads(gap_dir: Path) -> None:
    r = threedarm("export", "--format", "opensense", "g.csv", "-o", "os", cwd=gap_dir)
    assert r.returncode == 0, r.stderr
    ours = pd.read_csv(gap_dir / "out.csv")
    r = subprocess.run(
        [sys.executable, "-c", VALIDITY_SCRIPT], cwd=gap_dir / "os", capture_output=True,
        text=True, check=False, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    n, codes = r.stdout.strip().split(" ", 1)
    assert int(n) == len(ours)
    np.testing.assert_array_equal(np.array(codes.split(), int), ours["validity"].to_numpy())
    assert Validity.COASTING in set(ours["validity"])
