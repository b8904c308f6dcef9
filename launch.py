"""Run one RANT mission: ``python launch.py --robots 5 --weather rain``."""

import sys

from rant.app.launch_cmd import main

if __name__ == "__main__":
    sys.exit(main())
