"""The simulated subject acting out the calibration wizard: well, or with a chosen mistake.

The calibration wizard asks the person for a still pose, one swing, a forearm movement (to
tell the sensors apart) and then free movement. With simulated sensors a
:class:`SimulatedSubject` does what is asked, in the way chosen by ``execution`` (one of
:data:`EXECUTIONS`), so every quality check of the swing calibration can be shown and
tested:

* ``good``: still, then a 90° coronal swing of the straight arm, 3 s out and back;
* ``moved``: sways (2° rms) whenever they should stand still;
* ``small``: swings only 20° out;
* ``out_of_plane``: the arm also sweeps 60° forward about the vertical while it rises, so
  it turns about a tilted axis (a cone, not a vertical plane);
* ``swapped``: wears the sensor labelled upper on the forearm and vice versa;
* ``elbow_bent``: bends the elbow 25° during the swing;
* ``too_fast``: whips the arm out and back in 0.7 s;
* ``too_slow``: takes 30 s out and back (slower than the swing detection's thresholds).

The subject keeps one mounting (aligned, or a random one for "any orientation") over all
its movements: the sensors stay where they were strapped.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from threedarm_gui.core.samples import LOWER, UPPER, ImuSample
from threedarm_gui.devices.simulated import (
    Scenario,
    SimSettings,
    SimulatedArm,
    Simulator,
    default_simulator_factory,
)

#: Execution name → what the simulated subject does (shown in the wizard's dev box).
EXECUTIONS: dict[str, str] = {
    "good": "Good execution",
    "moved": "Moves during the still pose",
    "small": "Too small a swing",
    "out_of_plane": "Swing out of the plane",
    "swapped": "Sensors swapped (upper worn on the forearm)",
    "elbow_bent": "Elbow bent during the swing",
    "too_fast": "Swing too fast",
    "too_slow": "Swing too slow",
}

#: Still pose held "forever" (s): the person waits for the next instruction.
HOLD_S = 3600.0
#: Seconds the person waits, arm still, after being asked to swing.
SWING_LEAD_IN_S = 1.0
MOVED_SWAY_DEG = 2.0
SMALL_AMPLITUDE_DEG = 20.0
OUT_OF_PLANE_SWEEP_DEG = 60.0
ELBOW_BENT_DEG = 25.0
TOO_FAST_S = 0.7  # out and back
TOO_SLOW_S = 30.0

#: Keys of ``Scenario.params`` that this module's simulator factory consumes itself.
_SWAP_KEY = "swap_sensors"
_SWEEP_KEY = "swing_sweep_deg"
_OTHER = {UPPER: LOWER, LOWER: UPPER}


class _SwappedSensors:
    """A simulator whose two sensors are worn the wrong way round: the stream of the
    forearm sensor is labelled ``upper`` and vice versa."""

    def __init__(self, inner: Simulator) -> None:
        self._inner = inner

    def advance(self, t_end_s: float) -> list[ImuSample]:
        return [
            replace(s, sensor=_OTHER.get(s.sensor, s.sensor)) for s in self._inner.advance(t_end_s)
        ]


def _swept_swing_simulator(
    settings: SimSettings, scenario: Scenario, sweep_deg: float
) -> Simulator:
    """The swing of ``scenario`` with an extra turn about the vertical while the arm rises
    (0 → ``sweep_deg`` → 0 along the swing): the swing axis tilts out of the horizontal."""
    from threedarm_gui import sim
    from threedarm_gui.sim.angles import MinJerkPath
    from threedarm_gui.sim.arm import Z_AXIS, Factor, mirror_axis

    simulator = default_simulator_factory(settings, scenario)
    assert isinstance(simulator, sim.ArmSimulator)
    spec = simulator.config.movement
    t0, half = spec.still_s, spec.swing.duration_s / 2.0
    path = MinJerkPath((t0, t0 + half, t0 + 2 * half), (0.0, math.radians(sweep_deg), 0.0))
    axis = mirror_axis(Z_AXIS) if settings.side == "left" else Z_AXIS
    # The simulator turns GB into the upper arm through its shoulder factors; a turn about
    # the vertical put first acts in GB (like the movement's own horizontal sweep g2).
    simulator._shoulder = (Factor(axis, path), *simulator._shoulder)
    return simulator


def scenario_simulator_factory(settings: SimSettings, scenario: Scenario) -> Simulator:
    """``default_simulator_factory`` plus two acted mistakes: ``swap_sensors`` (bool) and
    ``swing_sweep_deg`` (float) in ``scenario.params``."""
    params = dict(scenario.params)
    swap = bool(params.pop(_SWAP_KEY, False))
    sweep = float(params.pop(_SWEEP_KEY, 0.0))
    plain = Scenario(scenario.movement, params)
    if sweep and scenario.movement == "swing":
        simulator = _swept_swing_simulator(settings, plain, sweep)
    else:
        simulator = default_simulator_factory(settings, plain)
    return _SwappedSensors(simulator) if swap else simulator


class SimulatedSubject:
    """Makes the person of ``arm`` act out the wizard's requests as ``execution`` says.

    ``any_orientation``: strap the sensors in random orientations (seeded by ``seed``)
    instead of aligned with the body. Installs :func:`scenario_simulator_factory` on ``arm``.
    """

    def __init__(
        self,
        arm: SimulatedArm,
        execution: str = "good",
        *,
        any_orientation: bool = False,
        seed: int = 0,
    ) -> None:
        self.arm = arm
        self.seed = seed
        self.execution = execution
        self.any_orientation = any_orientation
        arm.simulator_factory = scenario_simulator_factory

    @property
    def execution(self) -> str:
        return self._execution

    @execution.setter
    def execution(self, value: str) -> None:
        if value not in EXECUTIONS:
            raise ValueError(f"unknown execution {value!r}; known: {', '.join(EXECUTIONS)}")
        self._execution = value

    def _common(self) -> dict[str, Any]:
        from threedarm_gui.sim import Mounting

        mounting = Mounting.random(self.seed) if self.any_orientation else Mounting.aligned()
        params: dict[str, Any] = {"mounting": mounting}
        if self.execution == "swapped":
            params[_SWAP_KEY] = True
        if self.execution == "moved":
            params["still_sway_deg"] = MOVED_SWAY_DEG
        return params

    def hold_still(self) -> None:
        """Stand with the arm hanging down, palm to the thigh, until asked for more."""
        # The swing movement with a very long still pose: only it has the still-pose sway.
        self.arm.act("swing", still_s=HOLD_S, **self._common())

    def swing(self) -> None:
        """Swing the arm out to the side and back (after a short wait), then rest."""
        params = self._common()
        if self.execution == "small":
            params["amplitude_deg"] = SMALL_AMPLITUDE_DEG
        elif self.execution == "out_of_plane":
            params[_SWEEP_KEY] = OUT_OF_PLANE_SWEEP_DEG
        elif self.execution == "elbow_bent":
            params["elbow_bent_deg"] = ELBOW_BENT_DEG
        elif self.execution == "too_fast":
            params["duration_s"] = TOO_FAST_S
        elif self.execution == "too_slow":
            params["duration_s"] = TOO_SLOW_S
        self.arm.act("swing", still_s=SWING_LEAD_IN_S, still_after_s=HOLD_S, **params)

    def move_forearm(self) -> None:
        """Bend and turn the forearm (the upper arm stays nearly still)."""
        self.arm.act("flexpron", still_s=0.3, **self._common())

    def move_freely(self) -> None:
        """Move the arm around freely (after a short still moment)."""
        self.arm.act("free", still_s=0.5, **self._common())
