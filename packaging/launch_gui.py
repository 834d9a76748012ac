"""Entry script of the packaged desktop app (PyInstaller needs a file, not a module)."""

import sys

from threedarm_gui.ui.app import main

sys.exit(main())
