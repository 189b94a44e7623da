"""``python -m dlsq`` is the ``dlsq`` command."""
import sys

from dlsq.console import main

sys.exit(main())
