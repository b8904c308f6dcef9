"""``python -m rant ...`` is the ``rant`` command (``rant experiment NAME``, ``rant report``)."""

import sys

from rant.app.rant_cmd import main

sys.exit(main())
