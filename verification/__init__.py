"""Requirements, checks, engine, CLI and pytest plugin of the DLS qualification suite. Knows nothing of HTML."""
