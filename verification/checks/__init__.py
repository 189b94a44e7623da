"""Built-in checks.  Importing this package registers every check module listed here."""
import importlib

_MODULES = ("poles", "frequency", "step", "simulation", "qft")

for _m in _MODULES:
    try:
        importlib.import_module(f"{__name__}.{_m}")
    except ModuleNotFoundError as exc:  # a module not written yet; any other import error is real
        if exc.name != f"{__name__}.{_m}":
            raise
