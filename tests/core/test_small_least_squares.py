"""The small Levenberg–Marquardt solver reaches scipy's ``least_squares`` minimum (its
default method, the one it replaces) to within the tolerances, gives the Jacobian at the
solution, and the aligned refinement's hinge fit with it matches the fit with scipy's; the
command that uses it no longer imports ``scipy.optimize``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from threedarm_gui.core.small_least_squares import least_squares_lm

T = np.linspace(0.0, 3.0, 200)
Y = (
    2.5 * np.exp(-1.3 * T)
    + 0.5 * np.sin(2.1 * T)
    + 0.01 * np.random.default_rng(0).normal(size=200)
)


def _curve(p: np.ndarray) -> np.ndarray:
    return p[0] * np.exp(-p[1] * T) + p[2] * np.sin(p[3] * T) - Y


@pytest.mark.parametrize("x0", [[1.0, 1.0, 1.0, 2.0], [3.0, 0.5, 0.2, 1.8]])
def test_a_curve_fit_reaches_scipys_minimum(x0: list[float]) -> None:
    scale = [1.0, 0.1, 1.0, 0.1]
    ref = least_squares(_curve, x0, x_scale=scale)
    got = least_squares_lm(_curve, x0, scale)
    assert got.status in (1, 2, 3)
    assert np.abs(got.x - ref.x).max() < 1e-7
    assert abs(got.cost - ref.cost) <= 1e-9 * ref.cost
    assert np.allclose(got.jac, ref.jac, atol=1e-6)
    assert np.array_equal(got.fun, _curve(got.x))


def test_rosenbrock_from_the_classic_start() -> None:
    def f(p: np.ndarray) -> np.ndarray:
        return np.array([10.0 * (p[1] - p[0] ** 2), 1.0 - p[0]])

    got = least_squares_lm(f, [-1.2, 1.0])
    assert np.allclose(got.x, [1.0, 1.0], atol=1e-6) and got.cost < 1e-14


def test_the_evaluation_limit_and_a_bad_start() -> None:
    got = least_squares_lm(_curve, [1.0, 1.0, 1.0, 2.0], max_nfev=6)
    assert got.status == 0 and got.nfev >= 6
    with pytest.raises(ValueError, match="not finite"):
        least_squares_lm(lambda p: np.array([np.nan]), [0.0])


def test_the_hinge_fit_is_the_one_scipy_gave(monkeypatch: pytest.MonkeyPatch) -> None:
    import threedarm_gui.core.aligned_refinement as ar
    from threedarm_gui.core.accel_self_calibration import accel_corrected_streams
    from threedarm_gui.core.pipeline import TrackerConfig
    from threedarm_gui.sim import MovementSpec, Realism, SimConfig, simulate

    cfg = SimConfig(
        movement=MovementSpec(kind="free"), duration_s=70.0, seed=315,
        realism=Realism(("strap", "clock")),
    )  # fmt: skip
    streams, _ = accel_corrected_streams(simulate(cfg).streams, set())
    base = TrackerConfig(side=cfg.side)
    ours, rep = ar.refined_config(streams, base)
    monkeypatch.setattr(
        ar, "least_squares_lm", lambda f, x0, x_scale: least_squares(f, x0, x_scale=x_scale)
    )
    theirs, ref = ar.refined_config(streams, base)
    assert rep is not None and ref is not None and rep.ok and ref.ok
    assert abs(rep.heading_correction_deg - ref.heading_correction_deg) < 1e-5
    assert ours.calibration is not None and theirs.calibration is not None
    a, b = ours.calibration, theirs.calibration
    assert abs(a.lower_time_offset_s - b.lower_time_offset_s) < 1e-7
    assert np.abs(a.lower_sensor_to_segment - b.lower_sensor_to_segment).max() < 1e-7
    assert np.abs(a.upper_sensor_to_segment - b.upper_sensor_to_segment).max() < 1e-7


def test_process_does_not_import_scipy_optimize(tmp_path: Path) -> None:
    # Its import is a tenth of a second of every file's processing.
    from threedarm_gui.cli.main import main

    x, out = tmp_path / "x.csv", tmp_path / "o.csv"
    assert main(["simulate", "--movement", "free", "--duration", "30", "-o", str(x)]) == 0
    code = (
        "import sys\n"
        "from threedarm_gui.cli.main import main\n"
        f"assert main(['process', {str(x)!r}, '-o', {str(out)!r}]) == 0\n"
        "print(sorted(m for m in sys.modules if m.startswith('scipy.optimize')))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert out.exists() and run.stdout.strip().splitlines()[-1] == "[]"
