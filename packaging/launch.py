"""Entry script of both packaged programs (PyInstaller needs a file, not a module): the
executable's name chooses the desktop app (``threedarm-gui``) or the ``threedarm`` command
line, so one analysis of the dependencies serves both."""

import os
import sys

if os.path.basename(sys.executable).lower().startswith("threedarm-gui"):
    from threedarm_gui.ui.app import main
else:
    from threedarm_gui.cli.main import main

sys.exit(main())
