"""JSON Schemas of the recording's channels, so Foxglove (and any JSON Schema tool) knows each
field. Intent and command use the daemon's shipped schemas; the rest are stated here."""

from __future__ import annotations

import json
from functools import cache
from typing import Any

_NUM = {"type": "number"}
_VEC3 = {"type": "array", "items": _NUM, "minItems": 3, "maxItems": 3}
_VEC7 = {"type": "array", "items": _NUM, "minItems": 7, "maxItems": 7}

STATE_JSON = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "tatic.state.json/1",
    "title": "one tatic.state/1 record as JSON (display copy of the raw channel)",
    "type": "object",
    "properties": {
        "seq": {"type": "integer"}, "stamp": _NUM, "flags": {"type": "integer"},
        "segment": {"type": "integer"}, "q": _VEC7, "qd": _VEC7, "tau": _VEC7,
        "x_ref": _VEC3, "v_ref": _VEC3, "sigma": _NUM, "speed": _NUM, "p_ee": _VEC3,
        "quat_ee": {"type": "array", "items": _NUM, "minItems": 4, "maxItems": 4},
    },
}

CONTACT = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "tatic.contact/1",
    "title": "tatic contact estimate ({prefix}/contact)",
    "type": "object",
    "properties": {
        "schema": {"const": "tatic.contact/1"}, "robot": {"type": "string"}, "stamp": _NUM,
        "episode_onset": _NUM, "link": {"type": ["string", "null"]},
        "link_index": {"type": "integer"}, "s": {"type": ["number", "null"]},
        "force": _VEC3, "point": {"oneOf": [{"type": "null"}, _VEC3]},
        "q": {"type": "integer"}, "valid": {"type": "boolean"},
        "probs": {"type": "object", "additionalProperties": _NUM},
    },
}

TASK = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "tatic.task/1",
    "title": "tatic task ({prefix}/task)",
    "type": "object",
    "properties": {
        "schema": {"const": "tatic.task/1"},
        "components": {"type": "array", "items": {"type": "object", "properties": {
            "name": {"type": "string"}, "position": _VEC3, "yaw": _NUM}}},
        "relations": {"type": "object", "properties": {
            "connected": {"type": "array"}, "prerequisite": {"type": "array"}}},
        "goals": {"type": "array", "items": {"type": "integer"}},
        "hw": {"type": "object"}, "history": {"type": "array", "items": {"type": "integer"}},
        "current": {"type": ["integer", "null"]},
    },
}

STATUS = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "tatic.status/1",
    "title": "tatic daemon status (reply of {prefix}/status)",
    "type": "object",
    "properties": {"schema": {"const": "tatic.status/1"}, "model_id": {"type": "string"},
                   "uptime_s": _NUM, "counters": {"type": "object"},
                   "rates_hz": {"type": "object"}, "degraded": {"type": "array"}},
}

GENERIC = {"$schema": "https://json-schema.org/draft/2020-12/schema", "type": "object"}


@cache
def shipped(name: str) -> dict[str, Any]:
    from tatic.protocol import SCHEMAS

    path = SCHEMAS / f"{name}.schema.json"
    return dict(json.loads(path.read_text()))


def for_channel(kind: str) -> dict[str, Any]:
    """The schema of a JSON channel by its key suffix (state: the JSON display copy)."""
    if kind in ("intent", "command"):
        return shipped(kind)
    return {"state": STATE_JSON, "contact": CONTACT, "task": TASK, "status": STATUS}.get(
        kind, GENERIC)
