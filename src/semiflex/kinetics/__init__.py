"""Labile crosslinks (Chapter 6)."""
