"""``kagami certs`` and ``kagami acl``: credentials for an authenticated deployment, and the access
control the router generates from the key table (printed for review or for an official ``zenohd``)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from kagami.runtime.access import access_control
from kagami.runtime.certs import ROUTER_HOSTS, make_credentials


def certs_main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="kagami certs", description="Make a credentials directory: a local CA, a certificate (common name = "
        "principal), key and password for every principal, and the router's user dictionary. Existing files are "
        "kept; run again on the same DIR to add what is missing. Copy to each machine only ca.pem and the folders "
        "of the principals it runs; keep ca.key offline.")
    parser.add_argument("dir", type=Path, help="directory to write (created; e.g. ./credentials)")
    parser.add_argument("--host", action="append", default=[],
                        help=f"a name or address clients reach the router by, besides {', '.join(ROUTER_HOSTS)} "
                             "(repeat; re-issues the router's certificate)")
    parser.add_argument("--force", action="store_true", help="remake everything (new CA, certificates, passwords)")
    args = parser.parse_args(list(argv))
    try:
        written = make_credentials(args.dir, tuple(args.host), force=args.force)
    except (OSError, ValueError) as exc:
        print(f"kagami certs: {exc}", file=sys.stderr)
        return 1
    for path in written:
        print(path)
    print(f"kagami certs: {len(written)} file(s) written under {args.dir}", file=sys.stderr)
    return 0


def acl_main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="kagami acl", description="Print the Zenoh access_control section the "
                                     "router generates from the key table (JSON; default deny).")
    parser.add_argument("--tls", action="store_true", help="subjects also by certificate common name (mutual TLS)")
    args = parser.parse_args(list(argv))
    print(json.dumps({"access_control": access_control(tls=args.tls)}, indent=2))
    return 0
