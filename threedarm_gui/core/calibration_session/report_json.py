"""Quality checks and reports as JSON for the sidecar and the saved calibrations.

JSON has no NaN: a figure that was not measured is written as null.
"""

from __future__ import annotations

from typing import Any

from threedarm_gui.core.aligned_refinement import AlignedHeadingReport
from threedarm_gui.core.json_values import finite_or_none
from threedarm_gui.core.swing_calibration import ElbowAxisReport, QualityCheck, QualityReport

#: Key of the elbow refinement's report in a calibration's quality report (the sidecar).
REFINEMENT_KEY = "elbow_refinement"

__all__ = [
    "REFINEMENT_KEY",
    "check_to_json",
    "checks_to_json",
    "finite_or_none",
    "refinement_to_json",
    "wants_refinement",
]


def check_to_json(c: QualityCheck) -> dict[str, Any]:
    """One check: name, passed, severity, measured and limit (in ``unit``), message."""
    return {
        "name": c.name,
        "passed": c.passed,
        "severity": c.severity,
        "measured": finite_or_none(c.measured),
        "limit": finite_or_none(c.limit),
        "unit": c.unit,
        "message": c.message,
    }


def checks_to_json(report: QualityReport) -> list[dict[str, Any]]:
    """Every check of ``report``, in order."""
    return [check_to_json(c) for c in report.checks]


def refinement_to_json(report: ElbowAxisReport) -> dict[str, Any]:
    """The elbow refinement's report (angles in degrees, ``t_anchor_s`` in s); an aligned
    calibration's also has the forearm sensor's ``relative_heading_deg`` and its std, and
    its clock offset ``lower_time_offset_ms`` (forearm stamp − upper stamp) with its std, and
    ``stretches``, the gap-free stretches its fit used (None: no fit)."""
    d: dict[str, Any] = {
        "ok": report.ok,
        "heading_correction_deg": finite_or_none(report.heading_correction_deg),
        "heading_std_deg": finite_or_none(report.heading_std_deg),
        "axis_tilt_deg": finite_or_none(report.axis_tilt_deg),
        "t_anchor_s": finite_or_none(report.t_anchor),
        "checks": checks_to_json(report.checks),
    }
    if isinstance(report, AlignedHeadingReport):
        d["relative_heading_deg"] = finite_or_none(report.relative_heading_deg)
        d["relative_std_deg"] = finite_or_none(report.relative_std_deg)
        d["lower_time_offset_ms"] = finite_or_none(1000.0 * report.lower_time_offset_s)
        d["lower_time_offset_std_ms"] = finite_or_none(1000.0 * report.lower_time_offset_std_s)
        fit = report.hinge_fit
        d["stretches"] = fit.stretches if fit is not None else None
        d["applied"] = {
            "heading": report.applied[0],
            "relative_heading": report.applied[1],
            "clock_offset": report.lag_applied,
        }
    return d


def wants_refinement(calibration: Any, quality: dict[str, Any] | None) -> bool:
    """True for a swing or aligned calibration not yet refined from the elbow."""
    if getattr(calibration, "method", None) not in ("swing", "aligned"):
        return False
    return quality is None or REFINEMENT_KEY not in quality
