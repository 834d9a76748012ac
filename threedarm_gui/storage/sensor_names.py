"""Which sensor names a session file may use.

The format's names are ``upper`` and ``lower`` (``core.samples.KNOWN_SENSORS``). Further
names may be added later: a name registered here as an *extension* (``trunk`` from the
start) is read with a warning that tools may ignore it; a name listed in the sidecar's
``sensors`` is read without a warning (the recorder declared it). Any other name is
refused, listing the names that are accepted.
"""

from __future__ import annotations

import re

from threedarm_gui.core.samples import KNOWN_SENSORS

_extensions: list[str] = ["trunk"]
_NAME_RE = re.compile(r"^[a-z][a-z0-9_]*$")


def register_extension_sensor(name: str) -> None:
    """Accept ``name`` (lowercase letters, digits, ``_``) as an extension sensor name."""
    if not _NAME_RE.match(name):
        raise ValueError(f"sensor name {name!r} must be lowercase letters, digits and _")
    if name not in KNOWN_SENSORS and name not in _extensions:
        _extensions.append(name)


def extension_sensors() -> tuple[str, ...]:
    """The registered extension names (beyond ``upper`` and ``lower``)."""
    return tuple(_extensions)


def is_valid_sensor_name(name: str) -> bool:
    """Whether ``name`` could be a sensor name at all (the writer's check)."""
    return bool(_NAME_RE.match(name))
