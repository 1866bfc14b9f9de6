"""The Zenoh access-control list of a Kagami deployment, generated from the key table.

:data:`kagami.protocol.keys.TOPICS` says which principals publish and read each key; this module
turns it into the router's ``access_control`` section (Zenoh 1.x): default deny, one subject per
principal (its Zenoh username, and with TLS also its certificate common name), and rules so that
each principal may

- publish (``put``/``delete`` in) only the keys it owns, its own ``health/<id>`` keys and declare
  only its own liveliness tokens ``@alive/<id>``;
- subscribe (``declare_subscriber`` in, ``put``/``delete`` out) only to the keys it reads;
- watch and query every liveliness token of the stack (``kagami status``, the health checks).

Publishers also get ``declare_subscriber`` out on every key of the stack, so they see their
subscribers (a Zenoh client sends a put only where it knows of a subscriber): the router checks a
declaration against the rule's key expressions by inclusion, so a rule naming only the publisher's
own keys withheld every wildcard subscription (``health/*`` of the console and `kagami status`,
the recorder's ``**``) and their data never left the publisher. Seeing a declaration moves no data:
what a principal may put (ingress) and receive (egress) stays limited to its own keys. Keys are written for every robot namespace (``kagami/*/<suffix>``). Pure: no
Zenoh import; the router inserts :func:`access_control` into its config.
"""

from __future__ import annotations

from kagami.protocol.keys import PRINCIPALS, ROOT, TOPICS, Principal

PUBLISH_IN = ("put", "delete")
SUBSCRIBE_IN = ("declare_subscriber",)
TOKEN_IN = ("liveliness_token",)
WATCH_IN = ("declare_liveliness_subscriber", "liveliness_query")
WATCH_OUT = ("liveliness_token", "reply")

ALL_KEYS = f"{ROOT}/**"
"""What a ``reads_all`` principal may subscribe to (liveliness tokens are verbatim ``@alive`` chunks,
which ``**`` does not match: they have rules of their own)."""


def _k(suffix: str) -> str:
    return f"{ROOT}/*/{suffix}"


def publishes(p: Principal) -> list[str]:
    """Key expressions principal ``p`` may put on: the topics it owns and its health keys."""
    owned = [_k(t.suffix) for t in TOPICS if p.name in t.pub]
    return owned + [_k(f"health/{sid}") for sid in p.service_ids]


def reads(p: Principal) -> list[str]:
    """Key expressions principal ``p`` may subscribe to."""
    if p.reads_all:
        return [ALL_KEYS]
    return [_k(t.suffix) for t in TOPICS if p.name in t.readers]


def tokens(p: Principal) -> list[str]:
    """Liveliness tokens principal ``p`` may declare."""
    return [_k(f"@alive/{sid}") for sid in p.service_ids]


def _rule(rid: str, messages: tuple[str, ...], flow: str, keys: list[str]) -> dict:
    return {"id": rid, "messages": list(messages), "flows": [flow], "permission": "allow", "key_exprs": keys}


def rules_for(p: Principal) -> list[dict]:
    """The allow rules of one principal (ids ``<principal>-<what>``)."""
    out = [_rule(f"{p.name}-watch-in", WATCH_IN, "ingress", [_k("@alive/*")]),
           _rule(f"{p.name}-watch-out", WATCH_OUT, "egress", [_k("@alive/*")]),
           _rule(f"{p.name}-token", TOKEN_IN, "ingress", tokens(p))]
    pub, sub = publishes(p), reads(p)
    if pub:
        out += [_rule(f"{p.name}-publish", PUBLISH_IN, "ingress", pub),
                _rule(f"{p.name}-publish-match", SUBSCRIBE_IN, "egress", [ALL_KEYS])]
    if sub:
        out += [_rule(f"{p.name}-subscribe", SUBSCRIBE_IN, "ingress", sub),
                _rule(f"{p.name}-receive", PUBLISH_IN, "egress", sub)]
    return out


def subject_for(p: Principal, tls: bool) -> dict:
    """The subject of a principal: its username (and, with TLS, its certificate's common name too)."""
    subject: dict = {"id": p.name, "usernames": [p.name]}
    if tls:
        subject["cert_common_names"] = [p.name]
    return subject


def access_control(tls: bool = False, principals: tuple[Principal, ...] = PRINCIPALS) -> dict:
    """The ``access_control`` section of the router's Zenoh config (default deny).

    ``tls``: subjects must present a client certificate whose common name is the principal's name
    as well as that user's password (mutual TLS links only).
    """
    rules: list[dict] = []
    policies: list[dict] = []
    for p in principals:
        mine = rules_for(p)
        rules += mine
        policies.append({"id": f"{p.name}-policy", "subjects": [p.name], "rules": [r["id"] for r in mine]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": [subject_for(p, tls) for p in principals], "policies": policies}
