"""rmw_zenoh's naming on the wire: data key expressions, liveliness tokens, QoS, entity GIDs.

Every format here follows ros2/rmw_zenoh's `docs/design.md` ("Topic and Service name mapping
to Zenoh key expressions", "Graph Cache") and its `liveliness_utils` / `qos` sources, read for
the format only:

- data key: `<domain_id>/<fully qualified name without the leading slash>/<dds type>/<hash>`;
- liveliness token of a node:
  `@ros2_lv/<domain>/<session id>/<node id>/<node id>/NN/<enclave>/<namespace>/<node>`;
- of a publisher (MP), subscription (MS), service (SS) or client (SC): the node's fields with
  the entity id, then `/<topic>/<dds type>/<hash>/<qos>`;
- names are "mangled": every `/` becomes `%` (an empty namespace `/` becomes `%`);
- the QoS is compact: each field is left empty when it equals rmw_zenoh's default;
- an entity's GID is XXH3-128 of its liveliness key expression, the low 64 bits first, each
  half in the host's (little-endian) byte order.

Humble has no type hashes (REP 2016 arrived in Iron): its rmw_zenoh writes the literal
`TypeHashNotSupported` where the hash goes (see `HUMBLE_TYPE_HASH`).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

ADMIN_SPACE = "@ros2_lv"
HUMBLE_TYPE_HASH = "TypeHashNotSupported"
ENTITY_KINDS = ("NN", "MP", "MS", "SS", "SC")

# rmw's QoS enums (rmw/types.h), as rmw_zenoh writes them into tokens.
RELIABILITY = {"system_default": 0, "reliable": 1, "best_effort": 2}
DURABILITY = {"system_default": 0, "transient_local": 1, "volatile": 2}
HISTORY = {"system_default": 0, "keep_last": 1, "keep_all": 2}
LIVELINESS = {"system_default": 0, "automatic": 1, "manual_by_topic": 3}
# RMW_DURATION_INFINITE: the default deadline, lifespan and lease (rmw/time.h).
DURATION_INFINITE = (9223372036, 854775807)


@dataclass(frozen=True)
class QoS:
    """A topic's QoS in rmw's terms. The defaults are rmw_zenoh's own (qos.cpp), so a default
    QoS encodes as `::,:,:,:,,`."""

    reliability: str = "reliable"
    durability: str = "volatile"
    history: str = "keep_last"
    depth: int = 42
    deadline: tuple[int, int] = DURATION_INFINITE
    lifespan: tuple[int, int] = DURATION_INFINITE
    liveliness: str = "automatic"
    lease: tuple[int, int] = DURATION_INFINITE


RMW_ZENOH_DEFAULT_QOS = QoS()


def _diff(value: object, default: object, text: str) -> str:
    return "" if value == default else text


def qos_to_keyexpr(q: QoS) -> str:
    d = RMW_ZENOH_DEFAULT_QOS
    return ":".join([
        _diff(q.reliability, d.reliability, str(RELIABILITY[q.reliability])),
        _diff(q.durability, d.durability, str(DURABILITY[q.durability])),
        _diff(q.history, d.history, str(HISTORY[q.history])) + ","
        + _diff(q.depth, d.depth, str(q.depth)),
        ",".join(_diff(a, b, str(a)) for a, b in zip(q.deadline, d.deadline, strict=True)),
        ",".join(_diff(a, b, str(a)) for a, b in zip(q.lifespan, d.lifespan, strict=True)),
        _diff(q.liveliness, d.liveliness, str(LIVELINESS[q.liveliness])) + ","
        + ",".join(_diff(a, b, str(a)) for a, b in zip(q.lease, d.lease, strict=True)),
    ])


def keyexpr_to_qos(text: str) -> QoS:
    """The inverse of `qos_to_keyexpr` (empty fields are the defaults); ValueError if malformed."""
    parts = text.split(":")
    if len(parts) != 6:
        raise ValueError(f"QoS key {text!r} has {len(parts)} fields, not 6")
    hist, dl, ls, lv = (p.split(",") for p in parts[2:])
    if len(hist) != 2 or len(dl) != 2 or len(ls) != 2 or len(lv) != 3:
        raise ValueError(f"QoS key {text!r} is malformed")
    d = RMW_ZENOH_DEFAULT_QOS

    def enum(s: str, table: dict[str, int], default: str) -> str:
        if not s:
            return default
        inv = {v: k for k, v in table.items()}
        return inv[int(s)]

    def num(s: str, default: int) -> int:
        return int(s) if s else default

    return QoS(reliability=enum(parts[0], RELIABILITY, d.reliability),
               durability=enum(parts[1], DURABILITY, d.durability),
               history=enum(hist[0], HISTORY, d.history), depth=num(hist[1], d.depth),
               deadline=(num(dl[0], d.deadline[0]), num(dl[1], d.deadline[1])),
               lifespan=(num(ls[0], d.lifespan[0]), num(ls[1], d.lifespan[1])),
               liveliness=enum(lv[0], LIVELINESS, d.liveliness),
               lease=(num(lv[1], d.lease[0]), num(lv[2], d.lease[1])))


def mangle(name: str) -> str:
    return name.replace("/", "%")


def demangle(name: str) -> str:
    return name.replace("%", "/")


def dds_type_name(ros_type: str) -> str:
    """`std_msgs/msg/String` -> `std_msgs::msg::dds_::String_` (the CDR type name)."""
    parts = ros_type.split("/")
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"ROS type {ros_type!r} is not package/msg/Name")
    pkg, kind, name = parts
    return f"{pkg}::{kind}::dds_::{name}_"


def _check_name(name: str) -> None:
    # ROS 2 names: absolute, [A-Za-z0-9_/], no empty or digit-led tokens, no trailing slash.
    tokens = name.split("/")
    if not name.startswith("/") or (name != "/" and any(
            not t or t[0].isdigit() or not all(c.isalnum() or c == "_" for c in t)
            for t in tokens[1:])):
        raise ValueError(f"{name!r} is not a fully qualified ROS 2 name")


def fully_qualified(namespace: str, name: str) -> str:
    fq = name if name.startswith("/") else namespace.rstrip("/") + "/" + name
    _check_name(fq)
    return fq


def topic_key(domain_id: int, fq_name: str, ros_type: str, type_hash: str) -> str:
    """The Zenoh key a ROS 2 topic's samples are put on."""
    _check_name(fq_name)
    return f"{int(domain_id)}/{fq_name.strip('/')}/{dds_type_name(ros_type)}/{type_hash}"


@dataclass(frozen=True)
class NodeInfo:
    domain_id: int
    session_id: str  # the Zenoh session id, as its string form
    node_id: int
    namespace: str = "/"
    name: str = "tatic"
    enclave: str = "/"

    def __post_init__(self) -> None:
        _check_name(self.namespace)
        if not self.name or "/" in self.name:
            raise ValueError(f"node name {self.name!r} is not valid")


def node_token(node: NodeInfo) -> str:
    n = node
    return "/".join([ADMIN_SPACE, str(n.domain_id), n.session_id, str(n.node_id),
                     str(n.node_id), "NN", mangle(n.enclave), mangle(n.namespace),
                     mangle(n.name)])


def entity_token(node: NodeInfo, entity_id: int, kind: str, fq_name: str, ros_type: str,
                 type_hash: str, qos: QoS) -> str:
    if kind not in ENTITY_KINDS[1:]:
        raise ValueError(f"entity kind {kind!r} is not one of {ENTITY_KINDS[1:]}")
    _check_name(fq_name)
    n = node
    return "/".join([ADMIN_SPACE, str(n.domain_id), n.session_id, str(n.node_id),
                     str(entity_id), kind, mangle(n.enclave), mangle(n.namespace),
                     mangle(n.name), mangle(fq_name), dds_type_name(ros_type), type_hash,
                     qos_to_keyexpr(qos)])


@dataclass(frozen=True)
class Token:
    """A parsed liveliness token (what a ROS 2 graph cache reads from it)."""

    domain_id: int
    session_id: str
    node_id: str
    entity_id: str
    kind: str
    enclave: str
    namespace: str
    node: str
    topic: str | None = None
    dds_type: str | None = None
    type_hash: str | None = None
    qos: QoS | None = None


def parse_token(key: str) -> Token:
    parts = key.split("/")
    if len(parts) < 9 or parts[0] != ADMIN_SPACE or any(not p for p in parts):
        raise ValueError(f"{key!r} is not an rmw_zenoh liveliness token")
    kind = parts[5]
    if kind not in ENTITY_KINDS:
        raise ValueError(f"unknown entity kind {kind!r}")
    base = dict(domain_id=int(parts[1]), session_id=parts[2], node_id=parts[3],
                entity_id=parts[4], kind=kind, enclave=demangle(parts[6]),
                namespace=demangle(parts[7]), node=demangle(parts[8]))
    if kind == "NN":
        if len(parts) != 9:
            raise ValueError(f"node token {key!r} has {len(parts)} parts, not 9")
        return Token(**base)  # type: ignore[arg-type]
    if len(parts) != 13:
        raise ValueError(f"entity token {key!r} has {len(parts)} parts, not 13")
    return Token(**base, topic=demangle(parts[9]), dds_type=demangle(parts[10]),  # type: ignore[arg-type]
                 type_hash=demangle(parts[11]), qos=keyexpr_to_qos(parts[12]))


def entity_gid(token: str) -> bytes:
    """The 16-byte GID rmw_zenoh gives the entity that declares `token`."""
    import xxhash

    h = xxhash.xxh3_128_intdigest(token.encode())
    return struct.pack("<QQ", h & 0xFFFF_FFFF_FFFF_FFFF, h >> 64)
