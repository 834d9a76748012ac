"""Entry script of the packaged ``threedarm`` command line."""

import sys

from threedarm_gui.cli.main import main

sys.exit(main())
