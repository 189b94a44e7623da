"""dlsq: requirements-driven qualification of force-control loops of aerodynamic load simulators.

Subpackages (each mapped onto a top-level folder of the repository by ``package-dir``):
``dlsq.models`` (physics, rigs), ``dlsq.verification`` (requirements, checks, engine, CLI, pytest
plugin) and ``dlsq.reports`` (renders a qualification record).  The shipped requirement set is the
data package ``dlsq.paper_requirements`` (the repository's ``requirements/`` folder).
"""

__version__ = "0.2.0"

__all__ = ["__version__"]
