"""``python -m rant.security generate ...``: write per-role Zenoh configs for a mission."""

import sys

from rant.security.generate import main

sys.exit(main())
