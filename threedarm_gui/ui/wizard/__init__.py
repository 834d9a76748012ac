"""The calibration wizard (issue 5): sensors → subject → still pose → swing → result.

``CalibrationWizard(window)`` runs on the main window's live session; see ``wizard.py``.
The Qt-free parts (``live_signals``, ``outcome``, ``store``, ``relabel``) are usable alone.
"""

from threedarm_gui.ui.wizard.wizard import CalibrationWizard

__all__ = ["CalibrationWizard"]
