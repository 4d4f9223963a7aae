#pragma once

// `trocar log export --format mcap`: the whole recording as one MCAP file (mcap_writer.hpp) that
// Foxglove Studio and PlotJuggler open. One MCAP channel per LCM channel (topic = the LCM channel
// name, message_encoding "json"), one schema per trocar type (encoding "jsonschema", name
// `trocar.joint_state_t`), one Message record per decoded event: log_time = lcm-logger's receive
// time, publish_time = the message's own utime (the sender's wall clock; the receive time when
// utime is 0), both [ns]. Each message is a JSON object with every field of its .lcm type under
// its .lcm name in declaration order, arrays as JSON arrays, auth as {"writer", "counter", "mac"}
// (mac as 32 integers). Schema and message JSON come from the same field visitor (log_types.hpp)
// the CSV export walks. Non-finite doubles, which JSON cannot hold, are written as null.

#include <cstddef>
#include <cstdint>
#include <string>
#include <type_traits>
#include <vector>

#include "trocar/log_export.hpp"
#include "trocar/log_info.hpp"
#include "trocar/log_reader.hpp"
#include "trocar/log_types.hpp"

namespace trocar::log {

//! What export_mcap() writes where.
struct McapExportOptions {
  std::string out_file;               //!< the .mcap file (written as a temporary, then renamed)
  std::size_t chunk_size = 1u << 20;  //!< uncompressed records per zstd chunk [bytes]
  ProgressFn progress;                //!< optional progress callback
};

//! One LCM channel written as an MCAP channel.
struct McapChannel {
  std::string channel;         //!< LCM channel name = MCAP topic
  TypeId type = kUnknownType;  //!< message type
  int64_t messages = 0;        //!< Message records written [count]
  int64_t decode_errors = 0;   //!< events skipped: undecodable, or another type than the channel's first [count]
};

//! What export_mcap() did.
struct McapExportResult {
  std::string file;                           //!< the .mcap written
  std::vector<McapChannel> channels;          //!< sorted by channel name
  int64_t events = 0;                         //!< intact events read [count]
  int64_t messages = 0;                       //!< Message records written [count]
  uint32_t chunks = 0;                        //!< zstd chunks written [count]
  uint64_t bytes = 0;                         //!< size of the recording [bytes]
  uint64_t out_bytes = 0;                     //!< size of the .mcap [bytes]
  int64_t unknown_type_events = 0;            //!< events of no trocar type, not exported [count]
  int64_t overflow_events = 0;                //!< events on channels beyond the first kMaxExportChannels [count]
  std::vector<std::string> unknown_channels;  //!< channels of those events (at most 100)
  std::vector<LogDamage> damage;              //!< damaged regions skipped
  int64_t damage_count = 0;                   //!< damaged regions in all [count]
};

//! Exports `path` into options.out_file, one pass, memory bounded by one chunk. Never stops at
//! damage or undecodable messages (they are reported in the result).
//! @throw trocar::Error when the log cannot be read or the MCAP not written (nothing is left at
//! out_file then).
McapExportResult export_mcap(const std::string& path, const McapExportOptions& options);

//! MCAP schema name of type `id`: its LCM name with the package, "trocar.joint_state_t".
std::string mcap_schema_name(TypeId id);

//! The JSON schema (draft 2020-12) of type `id`: an object with every field in .lcm order.
//! @throw trocar::Error for kUnknownType.
std::string mcap_json_schema(TypeId id);

//! Appends `msg` as export_mcap() writes it (one JSON object, no newline) to `out`.
template <typename T>
void append_message_json(const T& msg, std::string& out);

//! Implementation detail of append_message_json, one overload per field kind.
namespace json_detail {
void put_int(std::string& out, int64_t x);
void put_double(std::string& out, double x);
void put_string(std::string& out, const std::string& s);

struct MessageJson {
  std::string& out;
  bool first = true;
  void key(const char* name) {
    out += first ? "{\"" : ",\"";
    first = false;
    out += name;
    out += "\":";
  }
  template <typename X>
  void value(const char* name, const X& x) {
    key(name);
    if constexpr (std::is_same_v<X, bool>) {
      out += x ? "true" : "false";
    } else if constexpr (std::is_floating_point_v<X>) {
      put_double(out, x);
    } else {
      put_int(out, static_cast<int64_t>(x));
    }
  }
  void text(const char* name, const std::string& s) {
    key(name);
    put_string(out, s);
  }
  void fixed(const char* name, const double* p, int n) {
    key(name);
    out += '[';
    for (int i = 0; i < n; ++i) {
      if (i) out += ',';
      put_double(out, p[i]);
    }
    out += ']';
  }
  template <typename X>
  void list(const char* name, const std::vector<X>& v) {
    key(name);
    out += '[';
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (i) out += ',';
      if constexpr (std::is_same_v<X, std::string>) {
        put_string(out, v[i]);
      } else if constexpr (std::is_floating_point_v<X>) {
        put_double(out, v[i]);
      } else {
        put_int(out, static_cast<int64_t>(v[i]));
      }
    }
    out += ']';
  }
  template <typename A>
  void auth(const char* name, const A& a) {
    key(name);
    out += "{\"writer\":";
    put_int(out, a.writer);
    out += ",\"counter\":";
    put_int(out, a.counter);
    out += ",\"mac\":[";
    for (std::size_t i = 0; i < sizeof a.mac; ++i) {
      if (i) out += ',';
      put_int(out, static_cast<uint8_t>(a.mac[i]));
    }
    out += "]}";
  }
};
}  // namespace json_detail

template <typename T>
void append_message_json(const T& msg, std::string& out) {
  json_detail::MessageJson v{out};
  fields(msg, v);
  out += v.first ? "{}" : "}";
}

}  // namespace trocar::log
