"""Checked-in JSON Schemas and the key table must match the code."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from kagami import protocol as p
from kagami.protocol import keys, schema

PROTOCOL_DIR = Path(schema.__file__).resolve().parents[2]


@pytest.mark.parametrize("mtype", p.MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_schema_file_matches_types(mtype: type[p.Message]) -> None:
    path = PROTOCOL_DIR / "schemas" / f"{mtype.__name__}.json"
    assert path.exists(), f"missing {path.name}: run `kagami schema --write`"
    assert path.read_text() == schema.render(mtype), f"{path.name} drifted from the types: run `kagami schema --write`"


def test_no_stray_schema_files() -> None:
    names = {f.stem for f in (PROTOCOL_DIR / "schemas").glob("*.json")}
    assert names == set(p.BY_NAME), "schema files without a message type"


def test_schema_validates_example_shape() -> None:
    s = schema.json_schema(p.JointState)
    assert s["$id"] == "kagami.JointState/2"
    assert json.dumps(s)


def test_readme_key_table_is_current() -> None:
    readme = (PROTOCOL_DIR / "README.md").read_text()
    assert keys.markdown_table() in readme, "protocol/README.md key table is stale: paste `kagami keys --markdown`"


def test_key_helpers() -> None:
    assert p.key("talos", "human/keypoints") == "kagami/talos/human/keypoints"
    assert p.alive_key("talos", "sync") == "kagami/talos/@alive/sync"
    assert p.topic_for_key("kagami/g1/robot/state").message is p.JointState
    assert p.topic_for_key("kagami/g1/health/sync").message is p.ServiceHealth
    with pytest.raises(KeyError):
        p.key("talos", "no/such/key")
    with pytest.raises(ValueError):
        p.key("bad robot", "human/head")
    with pytest.raises(KeyError):
        p.topic_for_key("other/thing")


def test_every_message_has_a_key() -> None:
    carried = {t.message for t in keys.TOPICS}
    assert carried == set(p.MESSAGE_TYPES)
