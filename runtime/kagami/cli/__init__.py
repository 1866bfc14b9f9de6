"""The kagami command line."""
