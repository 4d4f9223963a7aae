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
#include "trocar/error.hpp"

namespace trocar::log {
namespace {

namespace fs = std::filesystem;

// ---- cell formatting (appends to a reused std::string: no allocation once it has grown) ----------

void put_number(std::string& out, double x) {
  char text[32];
  const auto r = std::to_chars(text, text + sizeof text, x);
  out.append(text, r.ptr);
}
template <typename I>
void put_integer(std::string& out, I x) {
  char text[24];
  const auto r = std::to_chars(text, text + sizeof text, static_cast<int64_t>(x));
  out.append(text, r.ptr);
}
void put_text(std::string& out, const std::string& s) {
  out.push_back('"');
  for (char ch : s) {
    if (ch == '"') out.push_back('"');
    out.push_back(ch);
  }
  out.push_back('"');
}
template <typename X>
void put_value(std::string& out, const X& x) {
  if constexpr (std::is_same_v<X, std::string>) {
    put_text(out, x);
  } else if constexpr (std::is_floating_point_v<X>) {
    put_number(out, x);
  } else {
    put_integer(out, x);
  }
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

// One data row.
struct RowVisitor {
  std::string& out;
  const std::vector<int>& layout;
  std::vector<int>& longest;
  std::size_t slot = 0;
  template <typename X> void value(const char*, const X& x) {
    out.push_back(',');
    put_value(out, x);
  }
  void text(const char*, const std::string& s) {
    out.push_back(',');
    put_text(out, s);
  }
  void fixed(const char*, const double* p, int count) {
    for (int i = 0; i < count; ++i) {
      out.push_back(',');
      put_number(out, p[i]);
    }
  }
  template <typename X> void list(const char*, const std::vector<X>& v) {
    const int n = static_cast<int>(v.size());
    const int columns = layout[slot];
    for (int i = 0; i < columns; ++i) {
      out.push_back(',');
      if (i < n) put_value(out, v[static_cast<std::size_t>(i)]);
    }
    longest[slot] = std::max(longest[slot], n);
    ++slot;
  }
};

struct FileCloser {
  void operator()(std::FILE* f) const {
    if (f) std::fclose(f);
  }
};

struct CsvChannel {
  std::string file;
  TypeId type = kUnknownType;
  std::unique_ptr<std::FILE, FileCloser> out;
  std::vector<int> layout;   // columns per variable array
  std::vector<int> longest;  // longest array seen per variable array
  bool sized = false;
  bool wanted = true;  // second pass: only the channels being rewritten
  int64_t rows = 0;
  int columns = 0;
  int64_t decode_errors = 0;
};

struct PassResult {
  int64_t events = 0;
  int64_t unknown = 0;
  std::set<std::string> unknown_channels;
  std::vector<LogDamage> damage;
  int64_t damage_count = 0;
};

void write_all(CsvChannel& c, const std::string& text) {
  if (std::fwrite(text.data(), 1, text.size(), c.out.get()) != text.size()) {
    throw Error("log export: cannot write " + c.file + ": " + std::strerror(errno));
  }
}

// One pass over the log. `layouts` (second pass): the channels to write and their column counts.
PassResult run_pass(const std::string& path, const fs::path& dir, ChannelTable<CsvChannel>& table,
                    const std::vector<std::pair<std::string, std::vector<int>>>* layouts, const ProgressFn& progress) {
  LogReader reader(path);
  PassResult result;
  MessageSet messages;
  std::string row;
  row.reserve(4096);
  std::set<std::string> used_files;
  int64_t first_utime = 0;
  LogEvent ev;
  while (reader.next(ev)) {
    if (result.events == 0) first_utime = ev.utime;
    ++result.events;
    if (progress && (result.events & 0x3FFF) == 0) progress(reader.offset(), reader.file_size(), result.events);
    const TypeId type = find_type(ev.data, ev.size);
    bool created = false;
    const std::size_t k = table.find_or_add(ev.channel, created);
    CsvChannel& c = table.at(k);
    if (created) {
      c.type = type;
      if (layouts) {
        c.wanted = false;
        for (const auto& [name, sizes] : *layouts) {
          if (name == ev.channel) {
            c.wanted = true;
            c.layout = sizes;
            c.longest = sizes;
            c.sized = true;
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
      if (!c.out) {
        std::string name = csv_file_name(std::string(ev.channel));
        while (used_files.count(name)) name.insert(name.size() - 4, "_");
        used_files.insert(name);
        c.file = (dir / name).string();
        c.out.reset(std::fopen(c.file.c_str(), "w"));
        if (!c.out) throw Error("log export: cannot create " + c.file + ": " + std::strerror(errno));
        std::setvbuf(c.out.get(), nullptr, _IOFBF, 1 << 16);
        if (!c.sized) {
          SizeVisitor sizes{c.layout};
          fields(msg, sizes);
          c.longest = c.layout;
          c.sized = true;
        }
        row = "time_s,log_utime";
        HeaderVisitor header{row, c.layout};
        fields(msg, header);
        c.columns = header.columns + 2;
        row.push_back('\n');
        write_all(c, row);
      }
      row.clear();
      put_number(row, static_cast<double>(ev.utime - first_utime) / 1e6);
      row.push_back(',');
      put_integer(row, ev.utime);
      RowVisitor visitor{row, c.layout, c.longest};
      fields(msg, visitor);
      row.push_back('\n');
      write_all(c, row);
      ++c.rows;
    });
  }
  for (std::size_t i = 0; i < table.size(); ++i) {
    CsvChannel& c = table.at(i);
    if (c.out) {
      std::FILE* f = c.out.release();
      if (std::fclose(f) != 0) throw Error("log export: cannot write " + c.file + ": " + std::strerror(errno));
    }
  }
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

  ChannelTable<CsvChannel> first;
  const PassResult pass = run_pass(path, dir, first, nullptr, options.progress);
  ExportResult result;
  result.events = pass.events;
  result.unknown_type_events = pass.unknown;
  result.unknown_channels.assign(pass.unknown_channels.begin(), pass.unknown_channels.end());
  result.damage = pass.damage;
  result.damage_count = pass.damage_count;
  {
    std::error_code size_ec;
    result.bytes = fs::file_size(path, size_ec);
  }

  std::vector<std::pair<std::string, std::vector<int>>> regrow;
  for (std::size_t i = 0; i < first.size(); ++i) {
    const CsvChannel& c = first.at(i);
    if (c.longest != c.layout) regrow.emplace_back(first.name(i), c.longest);
  }
  ChannelTable<CsvChannel> second;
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
