#include "trocar/log_info.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <iomanip>
#include <ostream>
#include <sstream>
#include <tuple>

#include "channel_table.hpp"

namespace trocar::log {
namespace {

int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::string seconds(double s, int precision = 3) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(precision) << s;
  return out.str();
}

}  // namespace

double ChannelInfo::rate_hz() const {
  if (count < 2 || last_utime <= first_utime) return 0.0;
  return static_cast<double>(count - 1) / (1e-6 * static_cast<double>(last_utime - first_utime));
}

const ChannelInfo* LogInfo::find(const std::string& name) const {
  for (const ChannelInfo& c : channels) {
    if (c.channel == name) return &c;
  }
  return nullptr;
}

LogInfo analyze_log(const std::string& path, const ProgressFn& progress) {
  LogReader reader(path);
  LogInfo info;
  info.path = path;
  info.file_size = reader.file_size();
  ChannelTable<ChannelInfo> table(kMaxInfoChannels);
  std::vector<int64_t> last_seq;
  MessageSet messages;
  LogEvent ev;
  std::string why;
  ChannelEvent where;
  PassCounts counts;
  while (next_channel_event(reader, table, progress, ev, where, counts)) {
    const TypeId type = where.type;
    const std::size_t k = where.index;
    ChannelInfo& c = table.at(k);
    if (where.created) {
      c.channel = std::string(ev.channel);
      c.type = type;
      c.first_utime = ev.utime;
      last_seq.resize(table.size(), INT64_MIN);
    }
    if (c.count > 0) {
      const double gap = 1e-6 * static_cast<double>(ev.utime - c.last_utime);
      if (gap > c.max_gap_s) {
        c.max_gap_s = gap;
        c.max_gap_end_s = 1e-6 * static_cast<double>(ev.utime - counts.first_utime);
      }
    }
    ++c.count;
    c.bytes += ev.size;
    c.last_utime = ev.utime;
    if (type == kUnknownType) {
      ++info.unknown_type_events;
      continue;
    }
    if (type != c.type) ++c.other_types;
    int64_t seq = INT64_MIN;
    DecodeError error = DecodeError::kNone;
    with_type(type, [&]<typename T>(std::type_identity<T>) {
      T& msg = std::get<T>(messages);
      error = decode_checked(ev.data, ev.size, msg, &why);
      if (error == DecodeError::kNone) seq = msg.seq;
    });
    if (error != DecodeError::kNone) {
      ++c.decode_errors;
      ++info.decode_errors;
      if (c.first_decode_error.empty()) {
        c.first_decode_error = std::string(to_string(error)) + " at event index " + std::to_string(ev.index) +
                               " (byte offset " + std::to_string(ev.offset) + "): " + why;
      }
      continue;
    }
    int64_t& last = last_seq[k];
    if (last != INT64_MIN) {
      if (seq > last + 1) {
        ++c.seq_gaps;
        c.seq_missing += seq - last - 1;
      } else if (seq <= last) {
        ++c.seq_backwards;
      }
    }
    last = seq;
  }
  info.events = counts.events;
  info.overflow_events = counts.overflow;
  info.first_utime = counts.first_utime;
  info.last_utime = counts.last_utime;
  info.channels = table.take();
  std::sort(info.channels.begin(), info.channels.end(),
            [](const ChannelInfo& a, const ChannelInfo& b) { return a.channel < b.channel; });
  info.damage = reader.damage();
  info.damage_count = reader.damage_count();
  info.damaged_bytes = reader.damaged_bytes();
  return info;
}

void print_info(const LogInfo& info, std::ostream& out) {
  out << "file      " << info.path << " (" << info.file_size << " bytes)\n";
  out << "events    " << info.events << " on " << info.channels.size() << " channels, duration "
      << seconds(info.duration_s()) << " s\n";
  out << "errors    " << info.decode_errors << " decode error(s), " << info.unknown_type_events
      << " event(s) of unknown type, " << info.damage_count << " damaged region(s) (" << info.damaged_bytes
      << " bytes skipped)\n";
  if (info.overflow_events > 0) {
    out << "          " << info.overflow_events << " event(s) on channels beyond the first " << kMaxInfoChannels
        << " (not listed)\n";
  }
  out << "\n";
  std::size_t width = 7;
  for (const ChannelInfo& c : info.channels) width = std::max(width, c.channel.size());
  out << std::left << std::setw(static_cast<int>(width)) << "channel" << "  " << std::setw(22) << "type" << std::right
      << std::setw(9) << "count" << std::setw(10) << "rate Hz" << std::setw(11) << "max gap s" << std::setw(11)
      << "seq gaps" << std::setw(9) << "missing" << std::setw(8) << "back" << std::setw(9) << "errors"
      << std::setw(10) << "KB" << "\n";
  for (const ChannelInfo& c : info.channels) {
    out << std::left << std::setw(static_cast<int>(width)) << c.channel << "  " << std::setw(22) << type_name(c.type)
        << std::right << std::setw(9) << c.count << std::setw(10) << seconds(c.rate_hz(), 2) << std::setw(11)
        << seconds(c.max_gap_s) << std::setw(11) << c.seq_gaps << std::setw(9) << c.seq_missing << std::setw(8)
        << c.seq_backwards << std::setw(9) << c.decode_errors << std::setw(10)
        << seconds(static_cast<double>(c.bytes) / 1024.0, 1) << "\n";
  }
  bool header = false;
  for (const ChannelInfo& c : info.channels) {
    if (c.first_decode_error.empty() && c.other_types == 0) continue;
    if (!header) out << "\ndecode errors:\n";
    header = true;
    if (!c.first_decode_error.empty()) {
      out << "  " << c.channel << ": " << c.decode_errors << ", first: " << c.first_decode_error << "\n";
    }
    if (c.other_types) out << "  " << c.channel << ": " << c.other_types << " message(s) of another type than the first\n";
  }
  if (info.damage_count > 0) {
    out << "\ndamaged regions:\n";
    for (const LogDamage& d : info.damage) out << "  " << d.describe() << "\n";
    if (info.damage_count > static_cast<int64_t>(info.damage.size())) {
      out << "  ... and " << info.damage_count - static_cast<int64_t>(info.damage.size()) << " more\n";
    }
  }
}

std::string info_json(const LogInfo& info) {
  nlohmann::json channels = nlohmann::json::array();
  for (const ChannelInfo& c : info.channels) {
    channels.push_back({{"channel", c.channel},
                        {"type", type_name(c.type)},
                        {"count", c.count},
                        {"bytes", c.bytes},
                        {"rate_hz", c.rate_hz()},
                        {"first_s", 1e-6 * static_cast<double>(c.first_utime - info.first_utime)},
                        {"last_s", 1e-6 * static_cast<double>(c.last_utime - info.first_utime)},
                        {"max_gap_s", c.max_gap_s},
                        {"max_gap_end_s", c.max_gap_end_s},
                        {"seq_gaps", c.seq_gaps},
                        {"seq_missing", c.seq_missing},
                        {"seq_backwards", c.seq_backwards},
                        {"decode_errors", c.decode_errors},
                        {"other_types", c.other_types},
                        {"first_decode_error", c.first_decode_error}});
  }
  nlohmann::json damage = nlohmann::json::array();
  for (const LogDamage& d : info.damage) {
    damage.push_back({{"event_index", d.event_index}, {"offset", d.offset}, {"resume_offset", d.resume_offset},
                      {"what", d.what}});
  }
  const nlohmann::json j = {{"file", info.path},
                            {"file_size", info.file_size},
                            {"events", info.events},
                            {"first_utime", info.first_utime},
                            {"last_utime", info.last_utime},
                            {"duration_s", info.duration_s()},
                            {"channels", channels},
                            {"unknown_type_events", info.unknown_type_events},
                            {"overflow_events", info.overflow_events},
                            {"decode_errors", info.decode_errors},
                            {"damage_count", info.damage_count},
                            {"damaged_bytes", info.damaged_bytes},
                            {"damage", damage}};
  return j.dump(2) + "\n";
}

ProgressPrinter::ProgressPrinter(std::string what, std::ostream& err)
    : what_(std::move(what)), err_(err), start_ns_(now_ns()), last_ns_(start_ns_) {}

ProgressFn ProgressPrinter::callback() {
  return [this](uint64_t offset, uint64_t size, int64_t events) {
    const int64_t t = now_ns();
    if (t - start_ns_ < 1'000'000'000 || t - last_ns_ < 500'000'000) return;
    last_ns_ = t;
    printed_ = true;
    const double pct = size ? 100.0 * static_cast<double>(offset) / static_cast<double>(size) : 100.0;
    err_ << "\r" << what_ << ": " << std::fixed << std::setprecision(0) << pct << "% (" << std::setprecision(1)
         << static_cast<double>(offset) / 1e6 << " of " << static_cast<double>(size) / 1e6 << " MB, " << events
         << " events)" << std::flush;
  };
}

void ProgressPrinter::finish() {
  if (printed_) err_ << "\n";
  printed_ = false;
}

}  // namespace trocar::log
