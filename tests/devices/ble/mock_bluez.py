"""A private D-Bus with python-dbusmock's BlueZ plus emulated IMUs (``bluez_imu_template``).

``MockBluez`` starts a ``dbus-daemon`` on a unix socket in a temporary directory and the
mock on it, exposes ``env`` (``DBUS_SYSTEM_BUS_ADDRESS`` pointing at it) for the process
under test, and stops both by PID on ``close``. Control calls go through dbus-python.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[3]  # the repository root
TEMPLATE = Path(__file__).resolve().parent / "bluez_imu_template.py"

CONFIG = """<!DOCTYPE busconfig PUBLIC "-//freedesktop//DTD D-Bus Bus Configuration 1.0//EN"
 "http://www.freedesktop.org/standards/dbus/1.0/busconfig.dtd">
<busconfig>
  <type>session</type>
  <listen>unix:path={sock}</listen>
  <auth>EXTERNAL</auth>
  <policy context="default">
    <allow send_destination="*" eavesdrop="true"/>
    <allow eavesdrop="true"/>
    <allow own="*"/>
  </policy>
</busconfig>
"""


def missing_requirements() -> str | None:
    """Why the mocked-BlueZ tests cannot run here, or None."""
    if shutil.which("dbus-daemon") is None:
        return "dbus-daemon is not installed (Debian package dbus)"
    try:
        import dbus  # noqa: F401
        import dbusmock  # noqa: F401
    except ImportError as exc:
        return f"python-dbusmock / dbus-python missing: {exc}"
    return None


class MockBluez:
    def __init__(self, tmp: Path) -> None:
        import dbus

        self.tmp = tmp
        sock = tmp / "system_bus_socket"
        conf = tmp / "bus.conf"
        conf.write_text(CONFIG.format(sock=sock), encoding="utf-8")
        self.address = f"unix:path={sock}"
        self.daemon = subprocess.Popen(
            ["dbus-daemon", "--nofork", f"--config-file={conf}"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        self.mock: subprocess.Popen[bytes] | None = None
        try:
            self._wait(lambda: sock.exists(), "dbus-daemon socket")
            self.env = {
                **os.environ,
                "DBUS_SYSTEM_BUS_ADDRESS": self.address,
                "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
                "THREEDARM_CONFIG_DIR": str(tmp / "config"),
            }
            self.mock_log = (tmp / "dbusmock.log").open("wb")
            self.mock = subprocess.Popen(
                [sys.executable, "-m", "dbusmock", "--system", "--template", str(TEMPLATE)],
                env=self.env,
                stdout=self.mock_log,
                stderr=subprocess.STDOUT,
            )
            self.bus = self._connect()
            self._wait(lambda: self.bus.name_has_owner("org.bluez"), "mocked org.bluez")
            self.ctl = dbus.Interface(self.bus.get_object("org.bluez", "/"), "org.bluez.Mock")
            self.ctl.AddAdapter("hci0", "threedarm-test")
        except BaseException:
            self.close()
            raise

    def _connect(self) -> Any:
        """A connection to the private bus. The socket file exists from the daemon's bind,
        a moment before it listens: a connection then is refused (a CI run hit that), so
        retry until one is accepted."""
        import dbus

        conn: list[Any] = []

        def accepted() -> bool:
            try:
                conn.append(dbus.bus.BusConnection(self.address))
            except dbus.exceptions.DBusException:
                if self.daemon.poll() is not None:
                    raise RuntimeError("dbus-daemon exited") from None
                return False
            return True

        self._wait(accepted, "a connection to dbus-daemon")
        return conn[0]

    def _wait(self, ready: Any, what: str, timeout_s: float = 10.0) -> None:
        t_end = time.monotonic() + timeout_s
        while not ready():
            if time.monotonic() > t_end:
                raise RuntimeError(f"{what} did not come up within {timeout_s:g} s")
            if self.mock is not None and self.mock.poll() is not None:
                raise RuntimeError(f"dbusmock exited: {(self.tmp / 'dbusmock.log').read_text()}")
            time.sleep(0.05)

    def add_imu(
        self,
        address: str,
        name: str,
        driver: str,
        rate_hz: float,
        clock_offset_s: float = 0.0,
        drift_ppm: float = 0.0,
    ) -> str:
        return str(
            self.ctl.AddImu(
                "hci0",
                address,
                name,
                driver,
                float(rate_hz),
                float(clock_offset_s),
                float(drift_ppm),
            )
        )

    def force_disconnect(self, address: str, down_s: float) -> None:
        self.ctl.ForceDisconnect(address, float(down_s))

    def sent(self, address: str) -> list[int]:
        return [int(s) for s in self.ctl.Sent(address)]

    def stats(self, address: str) -> dict[str, int]:
        return {str(k): int(v) for k, v in self.ctl.Stats(address).items()}

    def close(self) -> None:
        for proc in (self.mock, self.daemon):
            if proc is not None and proc.poll() is None:
                os.kill(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    os.kill(proc.pid, signal.SIGKILL)
                    proc.wait()
        if hasattr(self, "mock_log"):
            self.mock_log.close()
