// Reads a `trocar log export --format mcap` file back with @mcap/core (the library Foxglove's own
// tools use): the indexed reader (summary, chunk indexes, message indexes, summary CRC, chunk
// CRCs) and the stream reader (every record in file order, chunk CRCs), and the data section CRC.
// Prints one line per message, in log-time order:
//   <topic> TAB <log_time ns> TAB <publish_time ns> TAB <sequence> TAB <schema name> TAB <message JSON as stored>
// then one line "#summary <JSON>". The message JSON is printed as stored (after checking it parses
// and has exactly its schema's fields in order) because JavaScript numbers cannot hold every int64.
// Exit 1 with a message on stderr when anything does not hold. Usage: node read_back.mjs FILE.mcap
import { open } from "node:fs/promises";
import { readFileSync } from "node:fs";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { crc32 } from "@foxglove/crc";
import { decompress } from "fzstd";

const file = process.argv[2];
if (!file) {
  console.error("usage: node read_back.mjs FILE.mcap");
  process.exit(2);
}
const fail = (what) => {
  console.error(`read_back: ${file}: ${what}`);
  process.exit(1);
};
const decompressHandlers = {
  zstd: (buffer, size) => decompress(buffer, new Uint8Array(Number(size))),
};

const handle = await open(file, "r");
const readable = {
  size: async () => BigInt((await handle.stat()).size),
  read: async (offset, size) => {
    const out = new Uint8Array(Number(size));
    const { bytesRead } = await handle.read(out, 0, out.length, Number(offset));
    if (bytesRead !== out.length) fail(`short read at ${offset}`);
    return out;
  },
};
const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
if (reader.header.profile !== "") fail(`profile "${reader.header.profile}", expected ""`);

const decoder = new TextDecoder("utf-8", { fatal: true });
const fieldsOf = new Map();  // schema id -> required field names in order
for (const [id, schema] of reader.schemasById) {
  if (schema.encoding !== "jsonschema") fail(`schema ${schema.name} encoding ${schema.encoding}`);
  const parsed = JSON.parse(decoder.decode(schema.data));
  if (parsed.type !== "object" || parsed.title !== schema.name) fail(`schema ${schema.name} is not an object schema`);
  fieldsOf.set(id, Object.keys(parsed.properties));
}
let count = 0;
let lastTime = -1n;
const out = [];
for await (const m of reader.readMessages({ validateCrcs: true })) {
  const channel = reader.channelsById.get(m.channelId);
  if (!channel) fail(`message on unknown channel ${m.channelId}`);
  if (channel.messageEncoding !== "json") fail(`channel ${channel.topic} encoding ${channel.messageEncoding}`);
  if (m.logTime < lastTime) fail(`message ${count} out of log-time order`);
  lastTime = m.logTime;
  const text = decoder.decode(m.data);
  const keys = Object.keys(JSON.parse(text));
  const expected = fieldsOf.get(channel.schemaId);
  if (keys.join(",") !== expected.join(",")) fail(`${channel.topic} message ${m.sequence}: fields ${keys} != schema ${expected}`);
  const schema = reader.schemasById.get(channel.schemaId).name;
  out.push(`${channel.topic}\t${m.logTime}\t${m.publishTime}\t${m.sequence}\t${schema}\t${text}`);
  if (out.length >= 4096) {
    process.stdout.write(out.join("\n") + "\n");
    out.length = 0;
  }
  ++count;
}
if (out.length) process.stdout.write(out.join("\n") + "\n");
await handle.close();

// Every record in file order, as a streaming player reads it.
const bytes = readFileSync(file);
const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
stream.append(bytes);
let streamMessages = 0;
for (let record; (record = stream.nextRecord());) {
  if (record.type === "Message") ++streamMessages;
}
if (!stream.done()) fail("the stream reader did not reach the footer");
const dataCrc = crc32(bytes.subarray(0, Number(reader.dataEndOffset)));
if (reader.dataSectionCrc !== dataCrc) fail(`data section CRC ${reader.dataSectionCrc} != computed ${dataCrc}`);

const stats = reader.statistics;
if (!stats) fail("no Statistics record in the summary");
if (stats.messageCount !== BigInt(count)) fail(`statistics say ${stats.messageCount} messages, read ${count}`);
if (streamMessages !== count) fail(`stream reader read ${streamMessages} messages, indexed reader ${count}`);
const summary = {
  messages: count,
  stream_messages: streamMessages,
  chunks: reader.chunkIndexes.length,
  channels: reader.channelsById.size,
  schemas: reader.schemasById.size,
  statistics_chunks: stats.chunkCount,
  data_section_crc: dataCrc,
};
process.stdout.write(`#summary ${JSON.stringify(summary)}\n`);
