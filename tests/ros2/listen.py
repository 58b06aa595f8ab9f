"""An outside ROS 2 listener for tests/ros2.rs, with Zenoh's own Python
package (eclipse-zenoh) and rosbags' CDR reader, knowing nothing of
codewheel's code.

It runs a Zenoh router on 127.0.0.1:PORT (multicast scouting and gossip
off), as rmw_zenohd does, and records for at most SECONDS (or until it
has COUNT readings messages) every sample under the domain's keys and
every liveliness token under @ros2_lv. Each sample's payload is decoded
with rosbags' deserializer for the type its key names; the type hash in
the key is checked against rosbags' own RIHS01 of that type. One JSON
object per line goes to OUT:
  {"kind": "token", "key": ...}
  {"kind": "sample", "key", "topic", "type", "hash_ok", "attachment_hex",
   "message": {...decoded fields...}}
  {"kind": "error", "key", "reason"}
"""

import json
import signal
import sys
import threading
import time

import zenoh
from rosbags.typesys import Stores, get_typestore

PORT, SECONDS, COUNT, OUT, DOMAIN = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), sys.argv[4], sys.argv[5]
store = get_typestore(Stores.ROS2_JAZZY)
lock = threading.Lock()
lines = []
readings = [0]


def ros_type(dds):
    # sensor_msgs::msg::dds_::JointState_ -> sensor_msgs/msg/JointState
    pkg, kind, _, name = dds.split("::")
    return f"{pkg}/{kind}/{name[:-1]}"


def plain(v):
    if hasattr(v, "__dataclass_fields__"):
        return {k: plain(getattr(v, k)) for k in v.__dataclass_fields__ if k != "__msgtype__"}
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if hasattr(v, "tolist"):
        t = v.tolist()
        return plain(t) if not isinstance(t, list) or len(t) <= 64 else {"len": len(t)}
    if isinstance(v, float) and v != v:
        return None  # NaN: JSON has none
    return v


def on_sample(sample):
    key = str(sample.key_expr)
    parts = key.split("/")
    record = {"kind": "sample", "key": key}
    try:
        topic = "/" + "/".join(parts[1:-2])
        typename = ros_type(parts[-2])
        record.update(topic=topic, type=typename, hash_ok=store.hash_rihs01(typename) == parts[-1])
        att = sample.attachment
        record["attachment_hex"] = None if att is None else bytes(att.to_bytes()).hex()
        msg = store.deserialize_cdr(bytes(sample.payload.to_bytes()), typename)
        record["message"] = plain(msg)
    except Exception as e:  # noqa: BLE001 - every failure is recorded for the test
        record = {"kind": "error", "key": key, "reason": repr(e)}
    with lock:
        lines.append(record)
        if record.get("topic", "").endswith("/codewheel/readings"):
            readings[0] += 1


def on_token(sample):
    with lock:
        lines.append({"kind": "token", "key": str(sample.key_expr), "put": str(sample.kind) == "SampleKind.PUT"})


config = zenoh.Config()
config.insert_json5("mode", '"router"')
config.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{PORT}"]))
config.insert_json5("scouting/multicast/enabled", "false")
config.insert_json5("scouting/gossip/enabled", "false")
session = zenoh.open(config)
subscriber = session.declare_subscriber(f"{DOMAIN}/**", on_sample)
tokens = session.liveliness().declare_subscriber("@ros2_lv/**", on_token, history=True)
print("listening", flush=True)
# SIGINT or SIGTERM ends the listening early; what was heard is written.
stop = [False]
for sig in (signal.SIGINT, signal.SIGTERM):
    signal.signal(sig, lambda *_: stop.__setitem__(0, True))
deadline = time.monotonic() + SECONDS
while time.monotonic() < deadline and not stop[0]:
    with lock:
        if readings[0] >= COUNT:
            break
    time.sleep(0.05)
time.sleep(0.3)
subscriber.undeclare()
tokens.undeclare()
session.close()
with lock, open(OUT, "w") as f:
    for r in lines:
        f.write(json.dumps(r) + "\n")
print(f"wrote {len(lines)}", flush=True)
