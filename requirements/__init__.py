"""The shipped requirement set of Nam & Hong (2002), installed as the data package
``dlsq.paper_requirements``.  This file holds no code; the requirements are the YAML files beside it."""
