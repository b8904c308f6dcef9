"""``python -m rant.experiments NAME ...`` is ``rant experiment NAME ...``."""

import sys

from rant.cli_main import main

sys.exit(main(["experiment", *sys.argv[1:]]))
