"""Renders a Qualification record (HTML, and helpers for JSON/JUnit). Decides nothing."""
