"""Everything ``threedarm metrics`` and the reports say about one tracked session.

:func:`session_metrics` gathers the ROM and repetitions of every angle (whole tracked
session and each marked task), the normative comparison and the exposure figures (whole
session and per hour) into JSON-ready data; the keys the contract fixes come first. The
thorax is the calibration's body frame (no thorax sensor).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from threedarm_gui.core import range_of_motion, second_thread
from threedarm_gui.core.exposure import exposure, exposure_per_hour
from threedarm_gui.core.joint_angles import THORAX_NOTE, JointAngles
from threedarm_gui.core.range_of_motion import (
    DEFAULT_PROMINENCE_DEG,
    NORMATIVE_SOURCE,
    RomSummary,
    Task,
    normative_comparison,
    summarise,
    task_to_json,
)

Array = NDArray[np.float64]


def task_summaries(
    t: Array,
    angles: JointAngles,
    tasks: Sequence[Task],
    prominence_deg: float = DEFAULT_PROMINENCE_DEG,
) -> list[tuple[Task, RomSummary]]:
    """ROM and repetitions of every angle within each task's time span."""
    a = angles.as_dict()
    out = []
    for task in tasks:
        m = (t >= task.t_start_s) & (t <= task.t_end_s)
        out.append((task, summarise(task.label, t, a, m, prominence_deg)))
    return out


def session_metrics(
    t: Array,
    angles: JointAngles,
    tracked: NDArray[np.bool_],
    tasks: Sequence[Task] = (),
    side: str = "right",
    prominence_deg: float = DEFAULT_PROMINENCE_DEG,
) -> dict[str, Any]:
    """The metrics of a session (module doc); ``tracked`` (N,) marks the samples counted."""
    a = angles.as_dict()
    tt = t[tracked]
    inc = angles.upper_arm_inclination[tracked]
    args = (
        tt,
        inc,
        angles.shoulder_flexion[tracked],
        angles.shoulder_abduction[tracked],
        angles.elbow_flexion[tracked],
    )
    if tt.size >= range_of_motion.PARALLEL_MIN_SAMPLES and second_thread.allowed():
        # A long session's hours beside its summary (numpy's and scipy's loops release
        # the GIL): the same figures, sooner.
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="exposure") as pool:
            per_hour = pool.submit(exposure_per_hour, *args)
            whole = summarise("session", t, a, tracked, prominence_deg)
            exp = exposure(*args, prominence_deg=prominence_deg)
            hours = per_hour.result()
    else:
        whole = summarise("session", t, a, tracked, prominence_deg)
        exp = exposure(*args, prominence_deg=prominence_deg)
        hours = exposure_per_hour(*args)
    return {
        "duration_s": float(t[-1] - t[0]) if t.size else 0.0,
        "rom_deg": {k: v.to_json() for k, v in whole.rom.items()},
        "repetitions": {k: v.count for k, v in whole.repetitions.items()},
        "exposure": {
            **exp.to_json(),
            "per_hour": [{"start_s": s, **e.to_json()} for s, e in hours],
        },
        "side": side,
        "thorax": THORAX_NOTE,
        "tracked_from_s": float(tt[0]) if tt.size else None,
        "repetition_prominence_deg": prominence_deg,
        "repetition_details": {k: v.to_json() for k, v in whole.repetitions.items()},
        "normative": {
            "source": NORMATIVE_SOURCE,
            "rows": [
                {"movement": m, "measured_deg": v, "normal_deg": n}
                for m, v, n in normative_comparison(whole.rom)
            ],
        },
        "tasks": [
            {**task_to_json(task), **s.to_json()}
            for task, s in task_summaries(t, angles, tasks, prominence_deg)
        ],
    }
