"""Helpers shared by several twsbr test modules (on the path through pytest's pythonpath)."""
