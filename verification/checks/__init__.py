"""Built-in checks, one module per family.  ``verification.catalog`` imports them (registering
their checks); this package itself imports nothing."""
