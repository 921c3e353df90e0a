"""``python -m remobot_ros.cli``."""

import sys

from remobot_ros.cli import main

sys.exit(main())
