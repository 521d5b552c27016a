// The live view's test client, built only on Foxglove's own packages from the npm registry:
// @foxglove/ws-protocol (the WebSocket protocol client), @foxglove/rosmsg (the ros2msg schema
// parser) and @foxglove/rosmsg2-serialization (the CDR decoder). Nothing of rbla_ros is used.
//
//   node client.js --url ws://127.0.0.1:8765 --topics /joint_states,/diagnostics \
//                  --seconds 5 --out decoded.json
//
// It connects (retrying until --connect-timeout), subscribes to each topic once advertised,
// decodes every message for --seconds from the first message of the first topic, writes what
// it decoded as JSON and prints one line per topic.
'use strict';

const fs = require('fs');
const WebSocket = require('ws');
const { FoxgloveClient } = require('@foxglove/ws-protocol');
const { parse } = require('@foxglove/rosmsg');
const { MessageReader } = require('@foxglove/rosmsg2-serialization');

// foxglove-sdk 0.30.3 answers only this subprotocol; the client offers its own first.
const SDK_SUBPROTOCOL = 'foxglove.sdk.v1';

function args() {
  const out = { url: 'ws://127.0.0.1:8765', topics: '/joint_states,/diagnostics', seconds: 5,
                out: 'decoded.json', 'connect-timeout': 30 };
  const argv = process.argv.slice(2);
  for (let i = 0; i < argv.length; i += 2) out[argv[i].replace(/^--/, '')] = argv[i + 1];
  out.topics = out.topics.split(',');
  out.seconds = Number(out.seconds);
  out['connect-timeout'] = Number(out['connect-timeout']);
  return out;
}

function stampNs(stamp) {
  return (BigInt(stamp.sec) * 1000000000n + BigInt(stamp.nanosec)).toString();
}

function plain(topic, msg) {
  if (msg.position !== undefined) {
    return { stamp_ns: stampNs(msg.header.stamp), name: msg.name,
             position: Array.from(msg.position), velocity: Array.from(msg.velocity),
             effort: Array.from(msg.effort) };
  }
  if (msg.status !== undefined) {
    return { stamp_ns: stampNs(msg.header.stamp),
             status: msg.status.map((s) => ({ name: s.name, level: s.level, message: s.message,
                                             values: Object.fromEntries(
                                               s.values.map((v) => [v.key, v.value])) })) };
  }
  return msg;
}

function run(opts, deadline) {
  const ws = new WebSocket(opts.url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL, SDK_SUBPROTOCOL]);
  const client = new FoxgloveClient({ ws });
  const readers = new Map(); // subscription id -> { topic, reader }
  const got = Object.fromEntries(opts.topics.map((t) => [t, []]));
  let first = null;
  let finished = false;

  function finish(code, why) {
    if (finished) return;
    finished = true;
    if (why) console.error(`live client: ${why}`);
    try { client.close(); } catch (err) { /* already closed */ }
    fs.writeFileSync(opts.out, JSON.stringify({ url: opts.url, protocol: ws.protocol, got }));
    for (const topic of opts.topics) {
      const list = got[topic];
      const stamped = list.length > 0 && list[0].stamp_ns !== undefined;
      const stamps = list.map((m) => BigInt(stamped ? m.stamp_ns : m.log_ns));
      let ordered = true;
      for (let i = 1; i < stamps.length; i++) if (stamps[i] <= stamps[i - 1]) ordered = false;
      const span = stamps.length > 1 ? Number(stamps[stamps.length - 1] - stamps[0]) / 1e9 : 0;
      const rate = span > 0 ? (stamps.length - 1) / span : 0;
      const what = stamped ? 'stamps' : 'log times';
      console.log(`live client: ${topic}: ${list.length} messages decoded over ${span.toFixed(3)} s `
                  + `of ${what} (${rate.toFixed(1)} Hz), ${what} ${ordered ? 'in order' : 'OUT OF ORDER'}`);
    }
    process.exit(code);
  }

  ws.on('unexpected-response', (req, res) => {
    if (Date.now() > deadline) finish(1, `HTTP ${res.statusCode} from ${opts.url}`);
    else setTimeout(() => run(opts, deadline), 500);
  });
  client.on('error', (err) => {
    if (first === null && Date.now() < deadline) {
      setTimeout(() => run(opts, deadline), 500);
    } else {
      finish(1, `error: ${err.message}`);
    }
  });
  let connected = false;
  client.on('open', () => {
    connected = true;
    console.log(`live client: connected to ${opts.url} (subprotocol ${ws.protocol})`);
  });
  client.on('advertise', (channels) => {
    for (const ch of channels) {
      if (!opts.topics.includes(ch.topic) || [...readers.values()].some((r) => r.topic === ch.topic)) continue;
      if (ch.encoding !== 'cdr' || ch.schemaEncoding !== 'ros2msg') {
        finish(1, `${ch.topic}: encoding ${ch.encoding}/${ch.schemaEncoding}, not cdr/ros2msg`);
        return;
      }
      const reader = new MessageReader(parse(ch.schema, { ros2: true }));
      const id = client.subscribe(ch.id);
      readers.set(id, { topic: ch.topic, reader });
      console.log(`live client: subscribed to ${ch.topic} [${ch.schemaName}]`);
    }
  });
  client.on('message', ({ subscriptionId, timestamp, data }) => {
    const r = readers.get(subscriptionId);
    if (!r) return;
    const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
    const record = plain(r.topic, r.reader.readMessage(bytes));
    got[r.topic].push({ ...record, log_ns: timestamp.toString() });  // the server's log time
    if (first === null && r.topic === opts.topics[0]) {  // the window: from the first topic's first
      first = Date.now();
      setTimeout(() => finish(0), opts.seconds * 1000);
    }
  });
  client.on('close', () => {
    if (first !== null) finish(0);
    else if (connected) finish(1, `the server closed the connection before any ${opts.topics[0]} message`);
    // else: a failed attempt, retried by the error handler
  });
}

const opts = args();
const deadline = Date.now() + opts['connect-timeout'] * 1000;
setTimeout(() => {
  console.error('live client: timed out');
  process.exit(2);
}, (opts['connect-timeout'] + opts.seconds + 10) * 1000).unref();
process.on('beforeExit', () => {  // nothing left to wait for, and no verdict: a failure
  console.error('live client: ended with nothing decoded (no connection left)');
  process.exit(3);
});
run(opts, deadline);
