"""``python -m dlsq`` is the ``dlsq`` command."""
from dlsq.console import entry

entry()
