"""Renders a Qualification record (HTML). Decides nothing; reads only the record."""
from .html import render_html

__all__ = ["render_html"]
