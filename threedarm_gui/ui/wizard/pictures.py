"""Guidance pictures drawn with QPainter: the person in the still pose or swinging, the
still-pose countdown ring and the swing's angle gauge.

The person is seen from the front, so their right arm is on the viewer's left. Sensors are
drawn where they are strapped: the upper-arm sensor (blue) just above the elbow, the
forearm sensor (orange) just above the wrist.
"""

from __future__ import annotations

import math

from PySide6.QtCore import QPointF, QRectF, QSizeF, Qt, QTimer
from PySide6.QtGui import QColor, QFont, QPainter, QPainterPath, QPaintEvent, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget

UPPER_COLOUR = QColor(40, 110, 220)
LOWER_COLOUR = QColor(240, 140, 30)
BODY_COLOUR = QColor(90, 90, 100)
ARM_COLOUR = QColor(50, 50, 60)
GOOD = QColor(40, 160, 70)
WARN = QColor(230, 140, 20)
BAD = QColor(210, 50, 40)
FAINT = QColor(200, 200, 210)


def _pen(colour: QColor, width: float, style: Qt.PenStyle = Qt.PenStyle.SolidLine) -> QPen:
    pen = QPen(colour, width, style)
    pen.setCapStyle(Qt.PenCapStyle.RoundCap)
    pen.setJoinStyle(Qt.PenJoinStyle.RoundJoin)
    return pen


class PersonFigure(QWidget):
    """A standing person (front view) with the calibrated arm at ``arm_angle_deg`` from
    hanging (0 = down, palm to thigh; 90 = out to the side at shoulder height).

    ``animate_swing(True)`` loops the swing (3 s out and back, 1.5 s rest); ``live_angle_deg``
    draws the measured arm faintly on top, so the user sees where their arm is.
    """

    def __init__(self, side: str = "right", parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.side = side
        self.arm_angle_deg = 0.0
        self.live_angle_deg: float | None = None
        self.elbow_bend_deg = 0.0
        self.show_sensors = True
        self.highlight: str | None = None  # "upper" | "lower": draw that sensor bigger
        self.setMinimumSize(220, 260)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self._phase_s = 0.0
        self._timer = QTimer(self)
        self._timer.setInterval(40)
        self._timer.timeout.connect(self._tick)

    def set_side(self, side: str) -> None:
        self.side = side
        self.update()

    def animate_swing(self, on: bool) -> None:
        if on:
            self._phase_s = 0.0
            self._timer.start()
        else:
            self._timer.stop()
            self.arm_angle_deg = 0.0
        self.update()

    @property
    def animating(self) -> bool:
        return self._timer.isActive()

    def _tick(self) -> None:
        self._phase_s = (self._phase_s + 0.04) % 4.5
        # Minimum-jerk out (1.5 s) and back (1.5 s), then rest (1.5 s), like the simulator.
        p = self._phase_s
        if p < 3.0:
            u = p / 1.5 if p < 1.5 else (3.0 - p) / 1.5
            s = u * u * u * (10 - 15 * u + 6 * u * u)
            self.arm_angle_deg = 90.0 * s
        else:
            self.arm_angle_deg = 0.0
        self.update()

    def set_pose(self, angle_deg: float) -> None:
        """Show the arm at a fixed angle (stops the animation)."""
        self._timer.stop()
        self.arm_angle_deg = angle_deg
        self.update()

    def paintEvent(self, event: QPaintEvent) -> None:
        p = QPainter(self)
        p.setRenderHint(QPainter.RenderHint.Antialiasing)
        w, h = self.width(), self.height()
        unit = min(w / 2.6, h / 2.3)  # person height ≈ 2 units
        cx, top = w / 2.0, (h - 2.0 * unit) / 2.0
        # Which way is the subject's outside, on screen: right arm on the viewer's left.
        out = -1.0 if self.side == "right" else 1.0
        head_r = 0.13 * unit
        neck = QPointF(cx, top + 2 * head_r + 0.04 * unit)
        sh_y = neck.y() + 0.08 * unit
        sh_half = 0.26 * unit
        hip_y = sh_y + 0.72 * unit
        p.setPen(_pen(BODY_COLOUR, max(2.0, 0.035 * unit)))
        p.setBrush(QColor(235, 235, 240))
        p.drawEllipse(QPointF(cx, top + head_r), head_r, head_r)
        torso = QPainterPath()
        torso.moveTo(cx - sh_half, sh_y)
        torso.lineTo(cx + sh_half, sh_y)
        torso.lineTo(cx + 0.18 * unit, hip_y)
        torso.lineTo(cx - 0.18 * unit, hip_y)
        torso.closeSubpath()
        p.drawPath(torso)
        leg_pen = _pen(BODY_COLOUR, 0.09 * unit)
        p.setPen(leg_pen)
        foot_y = top + 2.0 * unit
        p.drawLine(QPointF(cx - 0.1 * unit, hip_y), QPointF(cx - 0.13 * unit, foot_y))
        p.drawLine(QPointF(cx + 0.1 * unit, hip_y), QPointF(cx + 0.13 * unit, foot_y))
        # The other arm hangs relaxed.
        other = QPointF(cx - out * (sh_half + 0.05 * unit), sh_y + 0.02 * unit)
        p.drawLine(other, QPointF(other.x() - out * 0.04 * unit, sh_y + 0.68 * unit))

        shoulder = QPointF(cx + out * (sh_half + 0.05 * unit), sh_y + 0.02 * unit)
        upper_len, lower_len = 0.33 * unit, 0.36 * unit
        if self.live_angle_deg is not None:
            self._draw_arm(p, shoulder, out, self.live_angle_deg, 0.0, upper_len, lower_len,
                           QColor(40, 160, 70, 110), unit, sensors=False)  # fmt: skip
        if self.animating or self.arm_angle_deg > 0:
            # Swing path: a dashed arc from hanging to shoulder height.
            p.setPen(_pen(FAINT, max(1.5, 0.02 * unit), Qt.PenStyle.DashLine))
            p.setBrush(Qt.BrushStyle.NoBrush)
            r = upper_len + lower_len
            rect = QRectF(shoulder.x() - r, shoulder.y() - r, 2 * r, 2 * r)
            start = -90 * 16
            span = int(out * 90 * 16)  # from hanging down towards the outside
            p.drawArc(rect, start, span)
        self._draw_arm(p, shoulder, out, self.arm_angle_deg, self.elbow_bend_deg, upper_len,
                       lower_len, ARM_COLOUR, unit, sensors=self.show_sensors)  # fmt: skip
        self._draw_legend(p, out, shoulder, unit)
        p.end()

    def _draw_legend(self, p: QPainter, out: float, shoulder: QPointF, unit: float) -> None:
        font = QFont(self.font())
        font.setPointSizeF(9.0)
        p.setFont(font)
        p.setPen(BODY_COLOUR)
        label = f"{self.side} arm"
        x = shoulder.x() + out * 0.25 * unit - (60 if out < 0 else 0)
        p.drawText(QRectF(x, shoulder.y() - 0.32 * unit, 60, 18), Qt.AlignmentFlag.AlignCenter,
                   label)  # fmt: skip
        if not self.show_sensors:
            return
        y = self.height() - 22.0
        for i, (colour, text) in enumerate(
            ((UPPER_COLOUR, "upper-arm sensor"), (LOWER_COLOUR, "forearm sensor"))
        ):
            x0 = 8.0 + i * 130.0
            p.setBrush(colour)
            p.setPen(_pen(QColor(20, 20, 30), 1.0))
            p.drawRoundedRect(QRectF(x0, y + 3, 10, 14), 2, 2)
            p.setPen(BODY_COLOUR)
            p.drawText(QRectF(x0 + 15, y, 115, 20), Qt.AlignmentFlag.AlignVCenter, text)

    def _draw_arm(
        self,
        p: QPainter,
        shoulder: QPointF,
        out: float,
        angle_deg: float,
        bend_deg: float,
        upper_len: float,
        lower_len: float,
        colour: QColor,
        unit: float,
        *,
        sensors: bool,
    ) -> None:
        a = math.radians(angle_deg)
        d_u = QPointF(out * math.sin(a), math.cos(a))
        elbow = shoulder + d_u * upper_len
        b = a + math.radians(bend_deg)
        d_l = QPointF(out * math.sin(b), math.cos(b))
        wrist = elbow + d_l * lower_len
        p.setPen(_pen(colour, 0.085 * unit))
        p.drawLine(shoulder, elbow)
        p.drawLine(elbow, wrist)
        p.setBrush(colour)
        p.setPen(Qt.PenStyle.NoPen)
        p.drawEllipse(wrist + d_l * 0.05 * unit, 0.05 * unit, 0.05 * unit)
        if not sensors:
            return
        for colour_s, base, d, seg_len, name in (
            (UPPER_COLOUR, shoulder, d_u, upper_len, "upper"),
            (LOWER_COLOUR, elbow, d_l, lower_len, "lower"),
        ):
            centre = base + d * (0.8 * seg_len)
            size = 0.09 * unit * (1.5 if self.highlight == name else 1.0)
            p.save()
            p.translate(centre)
            p.rotate(-math.degrees(math.atan2(d.x(), d.y())))
            p.setBrush(colour_s)
            p.setPen(_pen(QColor(20, 20, 30), 1.5))
            p.drawRoundedRect(QRectF(-size / 2, -size * 0.7, size, size * 1.4), 3, 3)
            p.restore()


class CountdownRing(QWidget):
    """The still pose's countdown: a ring that fills over ``total_s`` with the seconds left
    in the middle; green while still, orange when the arm moved (the countdown restarted)."""

    def __init__(self, total_s: float = 10.0, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.total_s = total_s
        self.elapsed_s = 0.0
        self.state = "waiting"  # "waiting" | "still" | "moved" | "done"
        self.setMinimumSize(150, 150)

    def set_progress(self, elapsed_s: float, state: str) -> None:
        self.elapsed_s, self.state = elapsed_s, state
        self.update()

    def paintEvent(self, event: QPaintEvent) -> None:
        p = QPainter(self)
        p.setRenderHint(QPainter.RenderHint.Antialiasing)
        full = min(self.width(), self.height()) - 4
        width = max(6.0, full / 11)
        side = full - width  # the pen straddles the ring: keep all of it inside
        rect = QRectF((self.width() - side) / 2, (self.height() - side) / 2, side, side)
        p.setPen(_pen(FAINT, width))
        p.drawEllipse(rect)
        colour = {"still": GOOD, "done": GOOD, "moved": WARN}.get(self.state, FAINT)
        frac = min(1.0, self.elapsed_s / self.total_s) if self.total_s > 0 else 0.0
        if frac > 0:
            p.setPen(_pen(colour, width))
            p.drawArc(rect, 90 * 16, int(-frac * 360 * 16))
        left = max(0.0, self.total_s - self.elapsed_s)
        text = {"done": "✔", "moved": "↺"}.get(self.state, f"{math.ceil(left - 1e-6):d}")
        if self.state == "waiting":
            text = f"{self.total_s:g}"
        f = QFont(self.font())
        f.setPointSizeF(max(10.0, side / 4.5))
        f.setBold(True)
        p.setFont(f)
        p.setPen(colour if self.state != "waiting" else BODY_COLOUR)
        p.drawText(rect, Qt.AlignmentFlag.AlignCenter, text)
        p.end()


class AngleGauge(QWidget):
    """A quarter dial of the arm's angle from hanging, drawn as seen from the front (the
    right arm rises to the viewer's left): needle now, a mark at the highest angle reached,
    the target band (60–90°) and the minimum (30°); below it the swing plane's deviation
    against its limit."""

    def __init__(
        self, min_deg: float = 30.0, plane_limit_deg: float = 15.0, parent: QWidget | None = None
    ) -> None:
        super().__init__(parent)
        self.min_deg = min_deg
        self.plane_limit_deg = plane_limit_deg
        self.side = "right"
        self.angle_deg = 0.0
        self.peak_deg = 0.0
        self.plane_deg = 0.0
        self.setMinimumSize(220, 240)

    def set_values(self, angle_deg: float, peak_deg: float, plane_deg: float) -> None:
        self.angle_deg, self.peak_deg, self.plane_deg = angle_deg, peak_deg, plane_deg
        self.update()

    def paintEvent(self, event: QPaintEvent) -> None:
        p = QPainter(self)
        p.setRenderHint(QPainter.RenderHint.Antialiasing)
        w, h = self.width(), self.height()
        bar_h, text_h = 50.0, 34.0
        r = max(40.0, min(w - 40.0, h - bar_h - text_h - 20.0))
        out = -1.0 if self.side == "right" else 1.0
        # The shoulder sits in the top corner on the arm's side; the dial opens outwards.
        cx = (w + r) / 2.0 if out < 0 else (w - r) / 2.0
        centre = QPointF(cx, 10.0)
        rect = QRectF(centre.x() - r, centre.y() - r, 2 * r, 2 * r)

        def point(deg: float, radius: float) -> QPointF:
            a = math.radians(min(max(deg, 0.0), 120.0))
            return centre + QPointF(out * math.sin(a), math.cos(a)) * radius

        p.setPen(Qt.PenStyle.NoPen)
        for lo, hi, colour in ((0.0, self.min_deg, QColor(250, 225, 220)),
                               (self.min_deg, 60.0, QColor(250, 240, 205)),
                               (60.0, 90.0, QColor(215, 240, 215))):  # fmt: skip
            p.setBrush(colour)
            # Qt angles run counter-clockwise from 3 o'clock; hanging down is −90°.
            start = -90.0 - lo if out < 0 else -90.0 + lo
            p.drawPie(rect, int(start * 16), int(out * (hi - lo) * 16))
        p.setPen(_pen(BODY_COLOUR, 1.0))
        font = QFont(self.font())
        font.setPointSizeF(8.5)
        p.setFont(font)
        for deg in (0, 30, 60, 90):
            p.drawLine(point(deg, r * 0.92), point(deg, r))
            at = point(min(deg, 84.0), r * 0.8)  # the 90° label clear of a level needle
            p.drawText(QRectF(at - QPointF(15, 8), QSizeF(30, 16)),
                       Qt.AlignmentFlag.AlignCenter, f"{deg}°")  # fmt: skip
        if self.peak_deg > 0:
            p.setPen(_pen(BAD if self.peak_deg < self.min_deg else GOOD, 3.0))
            p.drawLine(point(self.peak_deg, r * 0.6), point(self.peak_deg, r))
        p.setPen(_pen(ARM_COLOUR, 6.0))
        p.drawLine(centre, point(self.angle_deg, r * 0.95))
        p.setBrush(ARM_COLOUR)
        p.drawEllipse(centre, 5.0, 5.0)
        font.setPointSizeF(11.0)
        font.setBold(True)
        p.setFont(font)
        p.setPen(ARM_COLOUR)
        top = centre.y() + r + 8
        p.drawText(
            QRectF(10, top, w - 20, text_h),
            Qt.AlignmentFlag.AlignCenter,
            f"Arm at {self.angle_deg:.0f}° · highest {self.peak_deg:.0f}° (aim for 60–90°)",
        )
        # Plane deviation bar: the limit is the mark in the middle.
        top += text_h
        frac = min(1.0, self.plane_deg / (2 * self.plane_limit_deg))
        colour = GOOD if self.plane_deg <= self.plane_limit_deg else BAD
        p.setPen(Qt.PenStyle.NoPen)
        p.setBrush(FAINT)
        p.drawRoundedRect(QRectF(10, top + 20, w - 20, 12), 5, 5)
        if frac > 0:
            p.setBrush(colour)
            p.drawRoundedRect(QRectF(10, top + 20, max(10.0, (w - 20) * frac), 12), 5, 5)
        p.setPen(_pen(ARM_COLOUR, 2.0))
        x_lim = 10 + (w - 20) * 0.5
        p.drawLine(QPointF(x_lim, top + 16), QPointF(x_lim, top + 36))
        font.setBold(False)
        font.setPointSizeF(9.0)
        p.setFont(font)
        p.drawText(
            QRectF(10, top, w - 20, 18),
            Qt.AlignmentFlag.AlignLeft,
            f"Out of the side plane: {self.plane_deg:.0f}° (limit {self.plane_limit_deg:.0f}°)",
        )
        p.end()
