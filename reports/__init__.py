"""Explanation reports: Jinja2 templates and matplotlib figures over plain explanation data."""
