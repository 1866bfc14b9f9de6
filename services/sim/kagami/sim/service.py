"""Kagami sim service: wiring to Zenoh (not implemented yet, see issue 4)."""

from __future__ import annotations

import sys

from kagami.runtime.service import not_implemented


def main(argv: list[str] | None = None) -> int:
    return not_implemented("sim", "issue 4")


if __name__ == "__main__":
    sys.exit(main())
