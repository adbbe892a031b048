"""``python -m fanfive.control`` runs the ``fanfive`` command line."""

import sys

from fanfive.control.commands.cli import main

sys.exit(main())
