"""Kagami."""
