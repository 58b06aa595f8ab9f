// The Foxglove WebSocket client of tests/foxglove.rs: connects to URL,
// subscribes to every channel the server advertises, decodes each message
// (CDR with the channel's ros2msg schema, JSON as JSON) and, once the readings
// of frame FRAMES - 1 have arrived or the server has closed, prints on stdout
// one JSON document: the channels and the decoded messages in arrival order.
//
//   node foxglove-client.cjs URL FRAMES
//
// Run with NODE_PATH pointing at the node_modules of tests/node/package.json.

"use strict";
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const { MessageReader } = require("@foxglove/rosmsg2-serialization");
const { parse } = require("@foxglove/rosmsg");
const WebSocket = require("ws");

const [url, framesArg] = process.argv.slice(2);
const lastFrame = Number(framesArg) - 1;
// The SDK's name of the protocol (foxglove.websocket.v1 renamed).
const ws = new WebSocket(url, ["foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws });
const subscriptions = new Map();
const out = { channels: [], messages: [], errors: [] };
let finished = false;

function finish(code) {
  if (finished) return;
  finished = true;
  // Log times are bigints, float64[] fields typed arrays: both made JSON.
  const plain = (_k, v) => (typeof v === "bigint" ? v.toString() : ArrayBuffer.isView(v) ? Array.from(v) : v);
  client.close();
  // Exit once the report is written: stdout to a pipe is written asynchronously.
  process.stdout.write(JSON.stringify(out, plain), () => process.exit(code));
}

client.on("error", (e) => out.errors.push(String(e && e.message ? e.message : e)));
client.on("close", () => finish(0));
client.on("advertise", (channels) => {
  for (const ch of channels) {
    let reader = null;
    if (ch.encoding === "cdr") {
      reader = new MessageReader(parse(ch.schema, { ros2: true }));
    }
    const id = client.subscribe(ch.id);
    subscriptions.set(id, { ch, reader });
    out.channels.push({
      topic: ch.topic,
      encoding: ch.encoding,
      schemaName: ch.schemaName,
      schemaEncoding: ch.schemaEncoding,
    });
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const sub = subscriptions.get(subscriptionId);
  if (!sub) {
    out.errors.push(`message on unknown subscription ${subscriptionId}`);
    return;
  }
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  let msg;
  try {
    msg = sub.reader ? sub.reader.readMessage(bytes) : JSON.parse(new TextDecoder().decode(bytes));
  } catch (e) {
    out.errors.push(`${sub.ch.topic}: ${e.message}`);
    return;
  }
  if (sub.ch.schemaName === "sensor_msgs/msg/CompressedImage") {
    // The picture itself stays out of the report: its size and JPEG's first bytes.
    const d = msg.data;
    msg = { header: msg.header, format: msg.format, bytes: d.length, jpeg_magic: d[0] === 0xff && d[1] === 0xd8 };
  }
  out.messages.push({ topic: sub.ch.topic, timestamp, msg });
  if (sub.ch.encoding === "json" && msg.frame === lastFrame) finish(0);
});
// A bound on the whole run, so that a server that never sends cannot hang the test.
setTimeout(() => {
  out.errors.push("gave up waiting for the last frame");
  finish(2);
}, 300000).unref();
