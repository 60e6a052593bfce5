"""``python -m wmra.cli`` runs the ``wmra`` command (as ``python -m wmra`` does)."""

import sys

from . import main

sys.exit(main())
