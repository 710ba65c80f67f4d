"""ROS 2 through rmw_zenoh's formats, checked without ROS 2: the documented key expressions and
liveliness tokens, published type hashes, CDR round trips, and a plain Zenoh subscriber that
receives and decodes what the daemon publishes with `[ros2] enabled = true`."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest

pytest.importorskip("rosbags")
pytest.importorskip("xxhash")

from tatic.protocol.net import endpoint, free_port, open_session  # noqa: E402
from tatic.ros2 import keys, messages  # noqa: E402
from tatic.ros2.attachment import Attachment  # noqa: E402
from tatic.ros2.config import Ros2Config  # noqa: E402
from tatic.ros2.outputs import Ros2Outputs  # noqa: E402

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
ADD_TWO_INTS_HASH = "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"


# ---------------------------------------------------------------- rmw_zenoh docs/design.md
def test_data_keys_match_the_documented_examples() -> None:
    assert keys.topic_key(0, "/chatter", "std_msgs/msg/String", STRING_HASH) == (
        "0/chatter/std_msgs::msg::dds_::String_/" + STRING_HASH)
    assert keys.topic_key(0, keys.fully_qualified("/robot1", "chatter"), "std_msgs/msg/String",
                          STRING_HASH) == (
        "0/robot1/chatter/std_msgs::msg::dds_::String_/" + STRING_HASH)
    assert keys.topic_key(2, "/add_two_ints", "example_interfaces/srv/AddTwoInts",
                          ADD_TWO_INTS_HASH) == (
        "2/add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/" + ADD_TWO_INTS_HASH)


DOC_TOKENS = [
    # (kind, session id, node, topic, type, hash, depth, token) from docs/design.md
    ("NN", "aac3178e146ba6f1fc6e6a4085e77f21", "listener", None, None, None, None,
     "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"),
    ("MS", "aac3178e146ba6f1fc6e6a4085e77f21", "listener", "/chatter", "std_msgs/msg/String",
     STRING_HASH, 10,
     "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/"
     "std_msgs::msg::dds_::String_/" + STRING_HASH + "/::,10:,:,:,,"),
    ("MP", "8b20917502ee955ac4476e0266340d5c", "talker", "/chatter", "std_msgs/msg/String",
     STRING_HASH, 7,
     "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
     "std_msgs::msg::dds_::String_/" + STRING_HASH + "/::,7:,:,:,,"),
    ("SS", "f9980ee0495eaafb3e38f0d19e2eae12", "add_two_ints_server", "/add_two_ints",
     "example_interfaces/srv/AddTwoInts", ADD_TWO_INTS_HASH, 10,
     "@ros2_lv/2/f9980ee0495eaafb3e38f0d19e2eae12/0/10/SS/%/%/add_two_ints_server/"
     "%add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/" + ADD_TWO_INTS_HASH
     + "/::,10:,:,:,,"),
    ("SC", "e1dc8d1b45ae8717fce78689cc655685", "add_two_ints_client", "/add_two_ints",
     "example_interfaces/srv/AddTwoInts", ADD_TWO_INTS_HASH, 10,
     "@ros2_lv/2/e1dc8d1b45ae8717fce78689cc655685/0/10/SC/%/%/add_two_ints_client/"
     "%add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/" + ADD_TWO_INTS_HASH
     + "/::,10:,:,:,,"),
]


@pytest.mark.parametrize("case", DOC_TOKENS, ids=[c[0] for c in DOC_TOKENS])
def test_liveliness_tokens_match_the_documented_examples(case) -> None:
    kind, zid, node, topic, rtype, thash, depth, expected = case
    info = keys.NodeInfo(domain_id=2, session_id=zid, node_id=0, name=node)
    if kind == "NN":
        got = keys.node_token(info)
    else:
        got = keys.entity_token(info, 10, kind, topic, rtype, thash, keys.QoS(depth=depth))
    assert got == expected
    tok = keys.parse_token(expected)
    assert (tok.kind, tok.domain_id, tok.session_id, tok.node, tok.namespace) == (
        kind, 2, zid, node, "/")
    if kind != "NN":
        assert tok.topic == topic and tok.type_hash == thash
        assert tok.qos == keys.QoS(depth=depth)


def test_qos_keyexpr_round_trip_and_defaults() -> None:
    assert keys.qos_to_keyexpr(keys.QoS()) == "::,:,:,:,,"
    q = keys.QoS(reliability="best_effort", durability="transient_local", history="keep_all",
                 depth=5, deadline=(1, 500), lifespan=(2, 0), liveliness="manual_by_topic",
                 lease=(3, 4))
    text = keys.qos_to_keyexpr(q)
    assert text == "2:1:2,5:1,500:2,0:3,3,4"
    assert keys.keyexpr_to_qos(text) == q
    with pytest.raises(ValueError):
        keys.keyexpr_to_qos("::,10:,:,")


def test_names_are_checked() -> None:
    assert keys.fully_qualified("/tatic/arm0", "contact/wrench") == "/tatic/arm0/contact/wrench"
    for bad in ("chatter", "/a//b", "/a/1b", "/a-b", "/a/"):
        with pytest.raises(ValueError):
            keys.topic_key(0, bad, "std_msgs/msg/String", STRING_HASH)
    with pytest.raises(ValueError):
        keys.dds_type_name("String")


def test_gid_is_xxh3_128_low_half_first() -> None:
    # XXH3-128 of the empty input is 99aa06d3014798d8 6001c324468d497f (high, low): rmw_zenoh
    # copies low64 then high64, each in little-endian byte order.
    assert keys.entity_gid("") == bytes.fromhex("7f498d4624c30160" "d8984701d306aa99")
    assert keys.entity_gid(DOC_TOKENS[1][-1]) != keys.entity_gid(DOC_TOKENS[2][-1])


def test_attachment_layout_is_zenoh_ext_serialization() -> None:
    import zenoh.ext as ze

    gid = bytes(range(16))
    att = Attachment(5, 1_700_000_000_123_456_789, gid)
    raw = att.encode()
    assert len(raw) == 33 and raw[16] == 16
    # The same bytes as zenoh-ext's serializer writes for (int64, int64, [u8; 16]), which is
    # what rmw_zenoh's AttachmentData uses.
    ref = ze.z_serialize((ze.Int64(5), ze.Int64(1_700_000_000_123_456_789), gid)).to_bytes()
    assert raw == ref
    assert Attachment.decode(raw) == att
    with pytest.raises(ValueError):
        Attachment.decode(raw[:-1])


# ---------------------------------------------------------------- type hashes and CDR
PUBLISHED_HASHES = {
    # As `ros2 topic info --verbose` and rosidl's generated type descriptions give them.
    "std_msgs/msg/String": STRING_HASH,
    "geometry_msgs/msg/WrenchStamped":
        "RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77",
    "geometry_msgs/msg/PointStamped":
        "RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897",
    "builtin_interfaces/msg/Time":
        "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
}


@pytest.mark.parametrize("rtype", sorted(PUBLISHED_HASHES))
def test_type_hashes_match_published_values(rtype: str) -> None:
    assert messages.type_hash(rtype) == PUBLISHED_HASHES[rtype]
    assert messages.type_hash(rtype, "humble") == "TypeHashNotSupported"


def test_cdr_string_bytes_and_round_trip() -> None:
    text = json.dumps({"schema": "tatic.intent/1", "operator": "guide"})
    raw = messages.encode(messages.string(text))
    # Encapsulation CDR_LE (00 01 00 00), uint32 length including the NUL, the bytes, NUL.
    assert raw[:4] == b"\x00\x01\x00\x00"
    assert int.from_bytes(raw[4:8], "little") == len(text) + 1
    assert raw[8:8 + len(text)] == text.encode() and raw[8 + len(text)] == 0
    assert messages.decode(raw, messages.STRING).data == text


def test_cdr_wrench_and_point_round_trip() -> None:
    w = messages.decode(messages.encode(messages.wrench_stamped(12.345, "world", [1, -2, 3.5])),
                        messages.WRENCH_STAMPED)
    assert (w.header.stamp.sec, w.header.stamp.nanosec, w.header.frame_id) == (
        12, 345_000_000, "world")
    f = w.wrench.force
    assert (f.x, f.y, f.z) == (1.0, -2.0, 3.5)
    assert (w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z) == (0.0, 0.0, 0.0)
    p = messages.decode(messages.encode(messages.point_stamped(0.9999999999, "base", [0.5, 0.1,
                                                                                       0.6])),
                        messages.POINT_STAMPED)
    assert 0 <= p.header.stamp.nanosec <= 999_999_999
    assert (p.point.x, p.point.y, p.point.z) == (0.5, 0.1, 0.6)


# ---------------------------------------------------------------- on the wire
class Listener:
    """A plain eclipse-zenoh peer standing where `ros2 topic echo` would."""

    def __init__(self, ep: str, key: str) -> None:
        self.z = open_session(connect=[ep])
        self.samples: list[tuple[str, bytes, bytes]] = []
        self.cv = threading.Condition()
        self.sub = self.z.declare_subscriber(key, self._on)

    def _on(self, s) -> None:
        with self.cv:
            att = s.attachment.to_bytes() if s.attachment is not None else b""
            self.samples.append((str(s.key_expr), s.payload.to_bytes(), att))
            self.cv.notify_all()

    def wait(self, n: int, timeout: float = 10.0) -> list[tuple[str, bytes, bytes]]:
        deadline = time.monotonic() + timeout
        with self.cv:
            while len(self.samples) < n and time.monotonic() < deadline:
                self.cv.wait(0.05)
            return list(self.samples)

    def tokens(self, key: str = "@ros2_lv/0/**") -> list[str]:
        return sorted(str(r.ok.key_expr) for r in self.z.liveliness().get(key, timeout=3.0)
                      if r.ok is not None)


def test_outputs_reach_a_plain_zenoh_subscriber() -> None:
    ep = endpoint(free_port())
    z = open_session(listen=[ep])
    out = Ros2Outputs(z, Ros2Config(enabled=True), "tatic/arm0")
    try:
        wrench_key = out.wrench_pub.key
        assert wrench_key == ("0/tatic/arm0/contact/wrench/geometry_msgs::msg::dds_::"
                              "WrenchStamped_/" + PUBLISHED_HASHES[messages.WRENCH_STAMPED])
        lis = Listener(ep, "0/tatic/arm0/**")
        time.sleep(0.5)  # the subscriber's declaration reaches the publisher's session
        toks = lis.tokens()
        assert out.node.token_key in toks
        for p in (out.intent_pub, out.wrench_pub, out.point_pub, out.status_pub):
            assert p.token_key in toks
            t = keys.parse_token(p.token_key)
            assert (t.kind, t.node, t.namespace, t.topic) == ("MP", "tatic_daemon",
                                                             "/tatic/arm0", p.fq_name)
        ev = b'{"schema":"tatic.intent/1","seq":0,"operator":"guide"}'
        contact = {"stamp": 2.5, "force": [0.0, 12.0, -1.0], "point": [0.5, 0.1, 0.6]}
        out.intent(ev)
        out.contact(contact)
        out.contact(dict(contact, point=None, stamp=2.52))  # no isolated link: no point
        got = lis.wait(4)
        assert len(got) == 4
        pubs = {p.key: p for p in out.node.publishers}
        seen: dict[str, list] = {}
        for key, payload, att in got:
            pub = pubs[key]  # only the node's own keys
            a = Attachment.decode(att)
            assert a.gid == pub.gid  # the GID of the publisher's liveliness token
            assert abs(a.source_timestamp_ns - time.time_ns()) < 60e9
            seen.setdefault(pub.fq_name, []).append((a.sequence_number,
                                                     messages.decode(payload, pub.ros_type)))
        ns = "/tatic/arm0/"
        assert [(n, m.data) for n, m in seen[ns + "intent"]] == [(1, ev.decode())]
        w = seen[ns + "contact/wrench"]
        assert [n for n, _ in w] == [1, 2]
        assert [m.wrench.force.y for _, m in w] == [12.0, 12.0]
        assert [(m.header.stamp.sec, m.header.stamp.nanosec) for _, m in w] == [
            (2, 500_000_000), (2, 520_000_000)]
        (n, pt), = seen[ns + "contact/point"]
        assert n == 1 and (pt.point.x, pt.point.y, pt.point.z) == (0.5, 0.1, 0.6)
        assert pt.header.stamp == w[0][1].header.stamp
        lis.z.close()
    finally:
        out.close()
        z.close()


def test_daemon_publishes_ros2_status_and_intent(tmp_path) -> None:
    pytest.importorskip("tatic_core")
    from tatic.daemon.config import load_config
    from tatic.daemon.service import Daemon

    ep = endpoint(free_port())
    cfg = load_config(None, {"service": {"engine": "rule"}, "network": {"listen": [ep]},
                             "ros2": {"enabled": True, "status_period_s": 0.1}})
    d = Daemon(cfg)
    d.start()
    try:
        status_key = d.ros2.status_pub.key
        intent_key = d.ros2.intent_pub.key
        st = Listener(ep, status_key)
        it = Listener(ep, intent_key)
        plain: list[bytes] = []
        sub = it.z.declare_subscriber("tatic/arm0/intent",
                                      lambda s: plain.append(s.payload.to_bytes()))
        time.sleep(0.5)
        got = st.wait(2)
        assert len(got) >= 2
        status = json.loads(messages.decode(got[0][1], messages.STRING).data)
        assert status["schema"] == "tatic.status/1" and status["model_id"] == "rule-baseline/1"
        with d.lock:
            d.emit("resume", "stop", np.eye(5)[3], {}, None, 0, 0.5)
        ros = it.wait(1)
        deadline = time.monotonic() + 5
        while not plain and time.monotonic() < deadline:
            time.sleep(0.05)
        assert ros and plain
        # The same JSON on both: the tatic key and the ROS 2 topic.
        assert messages.decode(ros[0][1], messages.STRING).data.encode() == plain[0]
        sub.undeclare()
        for lis in (st, it):
            lis.z.close()
    finally:
        d.stop()


def test_bad_ros2_config_is_one_clear_error() -> None:
    from tatic.daemon.config import load_config
    from tatic.errors import TaticError

    with pytest.raises(TaticError, match="ros2.distro"):
        load_config(None, {"ros2": {"distro": "iron"}})
    with pytest.raises(TaticError, match="unknown key 'ros2.topic'"):
        load_config(None, {"ros2": {"topic": "x"}})
