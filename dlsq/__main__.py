"""``python -m dlsq`` is the ``dlsq`` command."""
import sys

from dlsq.verification.cli import main

sys.exit(main())
