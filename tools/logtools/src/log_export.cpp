#include "trocar/log_export.hpp"

#include <algorithm>
#include <charconv>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <set>
#include <tuple>
#include <type_traits>

#include "channel_table.hpp"
#include "csv_writer.hpp"
#include "trocar/error.hpp"

namespace trocar::log {
namespace {

namespace fs = std::filesystem;

// ---- cells, formatted in place into the channel's CsvWriter (no allocation, no call per row) ----

using csv::CsvWriter;

template <typename X>
void put_value(CsvWriter& out, const X& x) {
  if constexpr (std::is_same_v<X, std::string>) {
    out.put_char(',');
    out.put_quoted(x);
  } else {
    char* p = out.room(csv::kMaxNumberCell);
    *p++ = ',';
    if constexpr (std::is_floating_point_v<X>) {
      p = csv::put_double(p, x);
    } else {
      p = csv::put_int(p, static_cast<int64_t>(x));
    }
    out.commit(p);
  }
}
void put_integer(std::string& out, int x) {
  char text[16];
  out.append(text, csv::put_int(text, x));
}

// Header row: names, arrays expanded; variable arrays to the layout's sizes.
struct HeaderVisitor {
  std::string& out;
  const std::vector<int>& layout;
  std::size_t slot = 0;
  int columns = 0;
  void name(const char* n) {
    out.push_back(',');
    out.append(n);
    ++columns;
  }
  void indexed(const char* n, int i) {
    name(n);
    out.push_back('_');
    put_integer(out, i);
  }
  template <typename X> void value(const char* n, const X&) { name(n); }
  void text(const char* n, const std::string&) { name(n); }
  void fixed(const char* n, const double*, int count) {
    for (int i = 0; i < count; ++i) indexed(n, i);
  }
  template <typename X> void list(const char* n, const std::vector<X>&) {
    for (int i = 0; i < layout[slot]; ++i) indexed(n, i);
    ++slot;
  }
};

// Variable-array sizes of a message, in visit order.
struct SizeVisitor {
  std::vector<int>& sizes;
  template <typename X> void value(const char*, const X&) {}
  void text(const char*, const std::string&) {}
  void fixed(const char*, const double*, int) {}
  template <typename X> void list(const char*, const std::vector<X>& v) { sizes.push_back(static_cast<int>(v.size())); }
};

// One data row after its time columns.
struct RowVisitor {
  CsvWriter& out;
  const std::vector<int>& layout;
  std::vector<int>& longest;
  std::size_t slot = 0;
  template <typename X> void value(const char*, const X& x) { put_value(out, x); }
  void text(const char*, const std::string& s) { put_value(out, s); }
  void fixed(const char*, const double* p, int count) {
    for (int i = 0; i < count; ++i) put_value(out, p[i]);
  }
  template <typename X> void list(const char*, const std::vector<X>& v) {
    const int n = static_cast<int>(v.size());
    const int columns = layout[slot];
    const int filled = std::min(n, columns);
    for (int i = 0; i < filled; ++i) put_value(out, v[static_cast<std::size_t>(i)]);
    for (int i = filled; i < columns; ++i) out.put_char(',');
    longest[slot] = std::max(longest[slot], n);
    ++slot;
  }
};

struct CsvChannel {
  std::string file;
  TypeId type = kUnknownType;
  CsvWriter out;
  std::vector<int> layout;   // columns per variable array
  std::vector<int> longest;  // longest array seen per variable array
  bool sized = false;
  bool wanted = true;  // second pass: only the channels being rewritten
  int64_t rows = 0;
  int columns = 0;
  int64_t decode_errors = 0;
};

// A channel the second pass rewrites: its column counts and the file the first pass gave it.
struct Regrow {
  std::string channel;
  std::vector<int> sizes;
  std::string file;
};

struct PassResult {
  int64_t events = 0;
  int64_t overflow = 0;
  int64_t unknown = 0;
  std::set<std::string> unknown_channels;
  std::vector<LogDamage> damage;
  int64_t damage_count = 0;
};

// One pass over the log. `layouts` (second pass): the channels to write and their column counts.
PassResult run_pass(const std::string& path, const fs::path& dir, ChannelTable<CsvChannel>& table,
                    const std::vector<Regrow>* layouts, const ProgressFn& progress) {
  LogReader reader(path);
  PassResult result;
  MessageSet messages;
  std::set<std::string> used_files;
  LogEvent ev;
  ChannelEvent where;
  PassCounts counts;
  while (next_channel_event(reader, table, progress, ev, where, counts)) {
    const TypeId type = where.type;
    CsvChannel& c = table.at(where.index);
    if (where.created) {
      c.type = type;
      if (layouts) {
        c.wanted = false;
        for (const Regrow& r : *layouts) {
          if (r.channel == ev.channel) {
            c.wanted = true;
            c.layout = r.sizes;
            c.longest = r.sizes;
            c.sized = true;
            c.file = r.file;  // the same file as in the first pass, whatever other channels are called
          }
        }
      }
    }
    if (type == kUnknownType || type != c.type) {
      if (type == kUnknownType) {
        ++result.unknown;
        if (result.unknown_channels.size() < 100) result.unknown_channels.emplace(ev.channel);
      } else {
        ++c.decode_errors;  // another trocar type on a channel: not in this channel's columns
      }
      continue;
    }
    if (!c.wanted) continue;
    with_type(type, [&]<typename T>(std::type_identity<T>) {
      T& msg = std::get<T>(messages);
      if (decode_checked(ev.data, ev.size, msg) != DecodeError::kNone) {
        ++c.decode_errors;
        return;
      }
      if (!c.out.is_open()) {
        if (c.file.empty()) {
          std::string name = csv_file_name(std::string(ev.channel));
          while (used_files.count(name)) name.insert(name.size() - 4, "_");
          used_files.insert(name);
          c.file = (dir / name).string();
        }
        c.out.open(c.file);
        if (!c.sized) {
          SizeVisitor sizes{c.layout};
          fields(msg, sizes);
          c.longest = c.layout;
          c.sized = true;
        }
        std::string header_row = "time_s,log_utime";
        HeaderVisitor header{header_row, c.layout};
        fields(msg, header);
        c.columns = header.columns + 2;
        header_row.push_back('\n');
        c.out.put_raw(header_row.data(), header_row.size());
      }
      char* p = c.out.room(2 * csv::kMaxNumberCell);
      p = csv::put_micros_as_seconds(p, ev.utime - counts.first_utime);
      *p++ = ',';
      p = csv::put_int(p, ev.utime);
      c.out.commit(p);
      RowVisitor visitor{c.out, c.layout, c.longest};
      fields(msg, visitor);
      c.out.put_char('\n');
      ++c.rows;
    });
  }
  for (std::size_t i = 0; i < table.size(); ++i) table.at(i).out.close();
  result.events = counts.events;
  result.overflow = counts.overflow;
  result.damage = reader.damage();
  result.damage_count = reader.damage_count();
  return result;
}

}  // namespace

std::string csv_file_name(const std::string& channel) {
  std::string name = channel.empty() ? "_" : channel;
  for (char& ch : name) {
    const bool ok = (ch >= 'A' && ch <= 'Z') || (ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') || ch == '_' ||
                    ch == '-' || ch == '.';
    if (!ok) ch = '_';
  }
  return name + ".csv";
}

ExportResult export_csv(const std::string& path, const ExportOptions& options) {
  const fs::path dir(options.out_dir.empty() ? "." : options.out_dir);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw Error("log export: cannot create directory " + dir.string() + ": " + ec.message());

  ChannelTable<CsvChannel> first(kMaxExportChannels);
  const PassResult pass = run_pass(path, dir, first, nullptr, options.progress);
  ExportResult result;
  result.events = pass.events;
  result.unknown_type_events = pass.unknown;
  result.overflow_events = pass.overflow;
  result.unknown_channels.assign(pass.unknown_channels.begin(), pass.unknown_channels.end());
  result.damage = pass.damage;
  result.damage_count = pass.damage_count;
  {
    std::error_code size_ec;
    result.bytes = fs::file_size(path, size_ec);
  }

  std::vector<Regrow> regrow;
  for (std::size_t i = 0; i < first.size(); ++i) {
    const CsvChannel& c = first.at(i);
    if (c.longest != c.layout) regrow.push_back({first.name(i), c.longest, c.file});
  }
  ChannelTable<CsvChannel> second(kMaxExportChannels);
  if (!regrow.empty()) {
    result.passes = 2;
    run_pass(path, dir, second, &regrow, options.progress);
  }
  for (std::size_t i = 0; i < first.size(); ++i) {
    const CsvChannel& c = first.at(i);
    if (c.file.empty()) continue;
    ExportedChannel e{first.name(i), c.file, c.type, c.rows, c.columns, c.decode_errors};
    for (std::size_t j = 0; j < second.size(); ++j) {
      if (second.name(j) == e.channel && !second.at(j).file.empty()) e.columns = second.at(j).columns;
    }
    result.channels.push_back(std::move(e));
  }
  std::sort(result.channels.begin(), result.channels.end(),
            [](const ExportedChannel& a, const ExportedChannel& b) { return a.channel < b.channel; });
  return result;
}

}  // namespace trocar::log
