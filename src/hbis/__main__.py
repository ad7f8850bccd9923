"""``python -m hbis`` runs the command line."""

import sys

from hbis.cli import main

sys.exit(main())
