#include "log_columns.hpp"

#include <algorithm>
#include <string_view>
#include <tuple>
#include <type_traits>
#include <unordered_map>

#include "trocar/log_reader.hpp"
#include "trocar/log_types.hpp"

namespace trocar::python {
namespace {

// Appends one message's fields to its channel's columns; the first message creates them.
struct ColumnVisitor {
  std::vector<Column>& columns;
  bool create;
  std::size_t next = 0;

  Column& column(const char* name, Column::Kind kind) {
    if (create) {
      columns.emplace_back();
      columns.back().name = name;
      columns.back().kind = kind;
    }
    return columns[next++];
  }
  template <typename T>
  void value(const char* name, const T& x) {
    if constexpr (std::is_same_v<T, bool>) {
      column(name, Column::Kind::kBool).ints.push_back(x ? 1 : 0);
    } else if constexpr (std::is_floating_point_v<T>) {
      column(name, Column::Kind::kFloat).floats.push_back(static_cast<double>(x));
    } else {
      column(name, Column::Kind::kInt).ints.push_back(static_cast<int64_t>(x));
    }
  }
  void text(const char* name, const std::string& s) { column(name, Column::Kind::kText).texts.push_back(s); }
  void fixed(const char* name, const double* p, int n) {
    Column& c = column(name, Column::Kind::kFixed);
    c.width = n;
    c.floats.insert(c.floats.end(), p, p + n);
  }
  void list(const char* name, const std::vector<double>& v) {
    Column& c = column(name, Column::Kind::kList);
    c.floats.insert(c.floats.end(), v.begin(), v.end());
    c.offsets.push_back(static_cast<int64_t>(c.floats.size()));
  }
  void list(const char* name, const std::vector<std::string>& v) {
    Column& c = column(name, Column::Kind::kTextList);
    c.texts.insert(c.texts.end(), v.begin(), v.end());
    c.offsets.push_back(static_cast<int64_t>(c.texts.size()));
  }
};

}  // namespace

LogColumns read_log_columns(const std::string& path, const std::vector<std::string>& channels) {
  log::LogReader reader(path);
  log::TypeList messages;  // one instance per type, reused: arrays keep their capacity
  LogColumns out;
  std::unordered_map<std::string, std::size_t> index;
  std::vector<log::TypeId> types;
  log::LogEvent ev;
  while (reader.next(ev)) {
    if (out.events++ == 0) out.first_utime = ev.utime;
    if (!channels.empty() && std::find(channels.begin(), channels.end(), ev.channel) == channels.end()) continue;
    const log::TypeId type = log::find_type(ev.data, ev.size);
    if (type == log::kUnknownType) {
      ++out.unknown;
      continue;
    }
    auto [it, created] = index.try_emplace(std::string(ev.channel), out.channels.size());
    if (created) {
      out.channels.emplace_back();
      out.channels.back().channel = it->first;
      out.channels.back().type = log::type_name(type);
      types.push_back(type);
    }
    ChannelColumns& c = out.channels[it->second];
    if (types[it->second] != type) {  // another type on the same channel: not in these columns
      ++c.decode_errors;
      continue;
    }
    log::with_type(type, [&]<typename T>(std::type_identity<T>) {
      T& msg = std::get<T>(messages);
      if (log::decode_checked(ev.data, ev.size, msg) != log::DecodeError::kNone) {
        ++c.decode_errors;
        return;
      }
      ColumnVisitor visitor{c.columns, c.rows == 0};
      log::fields(msg, visitor);
      c.log_utime.push_back(ev.utime);
      ++c.rows;
    });
  }
  out.damage_count = reader.damage_count();
  return out;
}

}  // namespace trocar::python
