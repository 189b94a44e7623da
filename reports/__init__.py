"""Renders a Qualification record (HTML, and helpers for JSON/JUnit). Decides nothing."""
from .html import configuration_id, render_html

__all__ = ["render_html", "configuration_id"]
