"""``python -m quadctl``: the ``quadctl`` command."""

import sys

from quadctl.cli import main

sys.exit(main())
