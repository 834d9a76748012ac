"""The sensors panel: pick a kind of device (from the registry), scan, assign upper/lower,
connect; a table of each sensor's state, rate, loss, duplicates, battery and signal.

Bluetooth LE is the default kind; when this computer has no usable Bluetooth the main
window calls ``fall_back_to_simulated(reason)``, which selects the simulated sensors and
shows the reason above the device choices. Devices are listed as name, address (or the
OS's identifier) and signal strength; a remembered pair is preselected.
"""

from __future__ import annotations

from collections.abc import Mapping

from PySide6.QtCore import Signal
from PySide6.QtWidgets import (
    QComboBox,
    QFormLayout,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from threedarm_gui.devices import registry
from threedarm_gui.devices.base import DeviceInfo, DeviceStatus
from threedarm_gui.devices.simulated import MOVEMENTS

COLUMNS = (
    "Sensor",
    "Device",
    "State",
    "Rate (Hz)",
    "Received",
    "Lost",
    "Duplicates",
    "Battery",
    "Signal",
)
DEFAULT_KIND = "ble"  # real sensors first; no Bluetooth here → simulated, with the reason


class SensorsPanel(QWidget):
    """Emits ``scan_requested(kind)``, ``connect_requested(kind, upper, lower)``,
    ``disconnect_requested()`` and ``act_requested(movement)``; the main window does the
    asynchronous work and feeds back ``set_devices`` and ``show_status``."""

    scan_requested = Signal(str)
    connect_requested = Signal(str, object, object)  # kind, upper DeviceInfo, lower DeviceInfo
    disconnect_requested = Signal()
    act_requested = Signal(str)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.kind_box = QComboBox()
        for kind in registry.kinds():
            self.kind_box.addItem(kind.label, kind.name)
        self.select_kind(DEFAULT_KIND)
        self.notice = QLabel()
        self.notice.setWordWrap(True)
        self.notice.setVisible(False)
        self.scan_button = QPushButton("Scan")
        self.upper_box = QComboBox()
        self.lower_box = QComboBox()
        self.connect_button = QPushButton("Connect")
        self.disconnect_button = QPushButton("Disconnect")
        self.disconnect_button.setEnabled(False)
        self.movement_box = QComboBox()
        self.movement_box.addItems(list(MOVEMENTS))
        self.movement_box.setCurrentText("free")
        self.movement_box.setToolTip("What the simulated person does from now on")
        self.act_button = QPushButton("Act")
        self.table = QTableWidget(2, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(list(COLUMNS))
        self.table.verticalHeader().setVisible(False)
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        for row, name in enumerate(("upper", "lower")):
            self.table.setItem(row, 0, QTableWidgetItem(name))

        form = QFormLayout()
        form.addRow(self.notice)
        kind_row = QHBoxLayout()
        kind_row.addWidget(self.kind_box, 1)
        kind_row.addWidget(self.scan_button)
        form.addRow("Devices", kind_row)
        form.addRow("Upper arm", self.upper_box)
        form.addRow("Forearm", self.lower_box)
        buttons = QHBoxLayout()
        buttons.addWidget(self.connect_button)
        buttons.addWidget(self.disconnect_button)
        form.addRow(buttons)
        act_row = QHBoxLayout()
        act_row.addWidget(self.movement_box, 1)
        act_row.addWidget(self.act_button)
        form.addRow("Simulated", act_row)
        layout = QVBoxLayout(self)
        layout.addLayout(form)
        layout.addWidget(self.table, 1)

        self.scan_button.clicked.connect(lambda: self.scan_requested.emit(self.kind))
        self.connect_button.clicked.connect(self._on_connect)
        self.disconnect_button.clicked.connect(self.disconnect_requested)
        self.act_button.clicked.connect(
            lambda: self.act_requested.emit(self.movement_box.currentText())
        )

    @property
    def kind(self) -> str:
        return str(self.kind_box.currentData())

    def select_kind(self, name: str) -> bool:
        """Choose the kind of device ``name`` (registry key); False when it is not listed."""
        idx = self.kind_box.findData(name)
        if idx >= 0:
            self.kind_box.setCurrentIndex(idx)
        return idx >= 0

    def show_notice(self, text: str) -> None:
        """A lasting line above the choices (e.g. why simulated sensors are shown); "" hides."""
        self.notice.setText(text)
        self.notice.setVisible(bool(text))

    def fall_back_to_simulated(self, reason: str) -> None:
        """No usable real devices: select the simulated sensors and say why."""
        self.select_kind("sim")
        self.show_notice(f"{reason}. Showing simulated sensors instead.")

    @staticmethod
    def device_label(d: DeviceInfo) -> str:
        """Name, address (or the OS's identifier) and signal strength of a device."""
        address = "" if d.id == d.name or d.driver == "sim" else f" — {d.id}"
        rssi = f" ({d.rssi} dBm)" if d.rssi is not None else ""
        return f"{d.name}{address}{rssi}"

    def set_devices(
        self, devices: list[DeviceInfo], remembered: Mapping[str, str] | None = None
    ) -> None:
        """Fill the upper/lower choices. Preselected: the ``remembered`` pair (sensor →
        device id) when those devices were found, else sensors named ``…upper``/``…lower``,
        else the first two."""
        remembered = remembered or {}
        for box, role, default in ((self.upper_box, "upper", 0), (self.lower_box, "lower", 1)):
            box.clear()
            for d in devices:
                box.addItem(self.device_label(d), d)
            idx = next((i for i, d in enumerate(devices) if d.id == remembered.get(role)), -1)
            if idx < 0:
                idx = next((i for i, d in enumerate(devices) if d.id.endswith(role)), default)
            if idx < len(devices):
                box.setCurrentIndex(idx)

    def _on_connect(self) -> None:
        up, low = self.upper_box.currentData(), self.lower_box.currentData()
        if up is None or low is None:
            self.scan_requested.emit(self.kind)
            return
        self.connect_requested.emit(self.kind, up, low)

    def set_connected(self, connected: bool) -> None:
        self.connect_button.setEnabled(not connected)
        self.disconnect_button.setEnabled(connected)
        self.kind_box.setEnabled(not connected)
        self.scan_button.setEnabled(not connected)

    def show_status(self, statuses: dict[str, tuple[str, DeviceStatus]]) -> None:
        """``statuses``: sensor → (device name, status)."""
        for row, sensor in enumerate(("upper", "lower")):
            name, st = statuses.get(sensor, ("—", DeviceStatus()))
            lost_pct = 100.0 * st.lost / max(st.received + st.lost, 1)
            cells = (
                name,
                st.state.value
                + (f": {st.message}" if st.message and st.message != st.state.value else ""),
                f"{st.rate_hz:.1f}",
                str(st.received),
                f"{st.lost} ({lost_pct:.1f} %)",
                str(st.duplicates),
                "—" if st.battery_pct is None else f"{st.battery_pct} %",
                "—" if st.rssi is None else f"{st.rssi} dBm",
            )
            for col, text in enumerate(cells, start=1):
                item = self.table.item(row, col)
                if item is None:
                    self.table.setItem(row, col, QTableWidgetItem(text))
                elif item.text() != text:
                    item.setText(text)
