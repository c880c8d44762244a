"""`python -m botlab.hal.emulator [--world W] [--seed N] [--lidar-health ok|warning|error]`: see `program`."""

import sys

from .program import main

sys.exit(main())
