"""``python -m wmra`` runs the ``wmra`` command."""

import sys

from .cli import main

sys.exit(main())
