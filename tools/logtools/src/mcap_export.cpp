#include "trocar/mcap_export.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <set>
#include <tuple>
#include <type_traits>

#include "channel_table.hpp"
#include "csv_writer.hpp"
#include "trocar/error.hpp"
#include "trocar/mcap_writer.hpp"

namespace trocar::log {

namespace json_detail {

void put_int(std::string& out, int64_t x) {
  char text[24];
  out.append(text, csv::put_int(text, x));
}

void put_double(std::string& out, double x) {
  if (!std::isfinite(x)) {
    out += "null";  // JSON has no NaN or infinity
    return;
  }
  char text[32];
  out.append(text, csv::put_double(text, x));  // shortest form that reads back to the same double
}

void put_string(std::string& out, const std::string& s) {
  static constexpr char kHex[] = "0123456789abcdef";
  out += '"';
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += ch;
    } else if (c < 0x20) {
      out += "\\u00";
      out += kHex[c >> 4];
      out += kHex[c & 0xF];
    } else {
      out += ch;
    }
  }
  out += '"';
}

}  // namespace json_detail

namespace {

using Json = nlohmann::ordered_json;

// The JSON schema of a type, from the same visitor that writes its messages.
struct SchemaJson {
  Json properties = Json::object();
  std::vector<std::string> required;
  static Json number() { return {{"type", "number"}}; }
  static Json array(Json items) { return {{"type", "array"}, {"items", std::move(items)}}; }
  void add(const char* name, Json type) {
    properties[name] = std::move(type);
    required.emplace_back(name);
  }
  template <typename X>
  void value(const char* name, const X&) {
    if constexpr (std::is_same_v<X, bool>) {
      add(name, {{"type", "boolean"}});
    } else if constexpr (std::is_floating_point_v<X>) {
      add(name, number());
    } else {
      add(name, {{"type", "integer"}});
    }
  }
  void text(const char* name, const std::string&) { add(name, {{"type", "string"}}); }
  void fixed(const char* name, const double*, int n) {
    Json a = array(number());
    a["minItems"] = n;
    a["maxItems"] = n;
    add(name, std::move(a));
  }
  template <typename X>
  void list(const char* name, const std::vector<X>&) {
    if constexpr (std::is_same_v<X, std::string>) {
      add(name, array({{"type", "string"}}));
    } else if constexpr (std::is_floating_point_v<X>) {
      add(name, array(number()));
    } else {
      add(name, array({{"type", "integer"}}));
    }
  }
  template <typename A>
  void auth(const char* name, const A& a) {
    Json mac = array({{"type", "integer"}, {"minimum", 0}, {"maximum", 255}});
    mac["minItems"] = sizeof a.mac;
    mac["maxItems"] = sizeof a.mac;
    add(name, {{"type", "object"},
               {"description", "writer, counter and MAC of the message (auth_t)"},
               {"properties", {{"writer", {{"type", "integer"}}}, {"counter", {{"type", "integer"}}}, {"mac", mac}}},
               {"required", {"writer", "counter", "mac"}}});
  }
};

struct McapChannelRecord {
  TypeId type = kUnknownType;
  uint16_t id = 0;  // MCAP channel id, 0 until the first decoded message
  uint32_t sequence = 0;
  int64_t messages = 0;
  int64_t decode_errors = 0;
};

uint64_t to_ns(int64_t utime) { return utime > 0 ? static_cast<uint64_t>(utime) * 1000u : 0u; }

}  // namespace

std::string mcap_schema_name(TypeId id) { return std::string("trocar.") + type_name(id); }

std::string mcap_json_schema(TypeId id) {
  std::string text;
  const bool known = with_type(id, [&]<typename T>(std::type_identity<T>) {
    const T msg{};
    SchemaJson s;
    fields(msg, s);
    Json schema = {{"$schema", "https://json-schema.org/draft/2020-12/schema"},
                   {"title", mcap_schema_name(id)},
                   {"type", "object"},
                   {"properties", std::move(s.properties)},
                   {"required", s.required}};
    text = schema.dump();
  });
  if (!known) throw Error("log export: no JSON schema for type id " + std::to_string(id) + " (not a trocar type)");
  return text;
}

McapExportResult export_mcap(const std::string& path, const McapExportOptions& options) {
  LogReader reader(path);  // first: an unreadable log leaves no output behind
  mcap::WriterOptions writer_options;
  writer_options.chunk_size = options.chunk_size;
  mcap::Writer writer(options.out_file, writer_options);

  ChannelTable<McapChannelRecord> table(kMaxExportChannels);
  std::vector<uint16_t> schema_ids(kNumTypes, 0);  // per TypeId, 0 until its schema is written
  MessageSet messages;
  std::string json;
  json.reserve(4096);
  std::set<std::string> unknown_channels;
  McapExportResult result;
  LogEvent ev;
  ChannelEvent where;
  PassCounts counts;
  while (next_channel_event(reader, table, options.progress, ev, where, counts)) {
    McapChannelRecord& c = table.at(where.index);
    if (where.created) c.type = where.type;
    if (where.type == kUnknownType) {
      ++result.unknown_type_events;
      if (unknown_channels.size() < 100) unknown_channels.emplace(ev.channel);
      continue;
    }
    if (where.type != c.type) {
      ++c.decode_errors;  // another trocar type on a channel: not of the channel's schema
      continue;
    }
    with_type(c.type, [&]<typename T>(std::type_identity<T>) {
      T& msg = std::get<T>(messages);
      if (decode_checked(ev.data, ev.size, msg) != DecodeError::kNone) {
        ++c.decode_errors;
        return;
      }
      if (c.id == 0) {
        uint16_t& schema = schema_ids[static_cast<std::size_t>(c.type)];
        if (schema == 0) schema = writer.add_schema(mcap_schema_name(c.type), "jsonschema", mcap_json_schema(c.type));
        c.id = writer.add_channel(schema, ev.channel, "json");
      }
      json.clear();
      append_message_json(msg, json);
      const uint64_t log_time = to_ns(ev.utime);
      const uint64_t publish_time = msg.utime > 0 ? to_ns(msg.utime) : log_time;
      writer.add_message(c.id, c.sequence++, log_time, publish_time, json.data(), json.size());
      ++c.messages;
    });
  }
  const mcap::WriterStats stats = writer.finish();

  result.file = options.out_file;
  result.events = counts.events;
  result.overflow_events = counts.overflow;
  result.messages = static_cast<int64_t>(stats.messages);
  result.chunks = stats.chunks;
  result.out_bytes = stats.bytes;
  result.bytes = reader.file_size();
  result.unknown_channels.assign(unknown_channels.begin(), unknown_channels.end());
  result.damage = reader.damage();
  result.damage_count = reader.damage_count();
  for (std::size_t i = 0; i < table.size(); ++i) {
    const McapChannelRecord& c = table.at(i);
    if (c.type == kUnknownType) continue;
    result.channels.push_back({table.name(i), c.type, c.messages, c.decode_errors});
  }
  std::sort(result.channels.begin(), result.channels.end(),
            [](const McapChannel& a, const McapChannel& b) { return a.channel < b.channel; });
  return result;
}

}  // namespace trocar::log
