"""Kagami recorder."""
