"""``python -m threedarm_gui`` starts the desktop app."""

from threedarm_gui.ui.app import main

raise SystemExit(main())
