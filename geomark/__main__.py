"""``python -m geomark`` runs the ``geomark`` command."""

import sys

from .cli import main

sys.exit(main())
