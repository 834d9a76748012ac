"""The names of the ``threedarm`` subcommands (a leaf module: the commands may import it).

Each subcommand lives in ``threedarm_gui.cli.cmd_<name>`` with ``register(subparsers)``;
``cli.main`` imports only the one that runs.
"""

from __future__ import annotations

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS: tuple[str, ...] = (
    "process",
    "evaluate",
    "scan",
    "record",
    "orientation",
    "simulate",
    "export",
    "angles",
    "metrics",
    "report",
    "stream",
    "batch",
    "imu-calibrate",
)
