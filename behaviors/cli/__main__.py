"""`python -m botlab.behaviors.cli ...`: the `botlab` command."""

import sys

from botlab.behaviors.cli import main

sys.exit(main())
