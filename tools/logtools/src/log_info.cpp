#include "trocar/log_info.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <iomanip>
#include <limits>
#include <map>
#include <ostream>
#include <sstream>
#include <tuple>
#include <utility>

#include "channel_table.hpp"
#include "trocar/error.hpp"
#include "trocar/service/bus_auth.hpp"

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

//! One writer's order on one channel while the pass runs: the highest counter, and which of the
//! kWindow counters below it arrived (a ring of bits indexed by counter mod kWindow), so that a
//! late arrival is told from a duplicate. A counter further behind than that is counted as a
//! duplicate: no network reorders by a thousand messages, a replay does.
class WriterTrack {
 public:
  static constexpr int64_t kWindow = 1024;

  explicit WriterTrack(WriterInfo info) : info_(std::move(info)) {}

  void add(int64_t counter, int64_t utime) {
    if (info_.count++ == 0) {
      info_.first_counter = info_.last_counter = counter;
      info_.first_utime = utime;
      distinct_ = 1;
      mark(counter);
    } else if (counter > info_.last_counter) {
      const uint64_t step = static_cast<uint64_t>(counter) - static_cast<uint64_t>(info_.last_counter);
      if (step > 1) ++info_.gaps;
      // Forget the bits of the counters skipped over (they are the next ones of the ring).
      if (step >= static_cast<uint64_t>(kWindow)) {
        bits_.fill(0);
      } else {
        for (int64_t c = info_.last_counter + 1; c < counter; ++c) unmark(c);
      }
      info_.last_counter = counter;
      ++distinct_;
      mark(counter);
    } else if (static_cast<uint64_t>(info_.last_counter) - static_cast<uint64_t>(counter) >=
               static_cast<uint64_t>(kWindow)) {
      ++info_.duplicates;
    } else if (marked(counter)) {
      ++info_.duplicates;
    } else {
      ++info_.late;
      ++distinct_;
      mark(counter);
      info_.first_counter = std::min(info_.first_counter, counter);
    }
    info_.last_utime = utime;
  }

  //! The figures, missing counted now.
  WriterInfo finish() const {
    WriterInfo out = info_;
    if (out.count > 0) {
      const uint64_t span = static_cast<uint64_t>(out.last_counter) - static_cast<uint64_t>(out.first_counter);
      const uint64_t missing = span + 1 - std::min<uint64_t>(span + 1, static_cast<uint64_t>(distinct_));
      out.missing = static_cast<int64_t>(std::min<uint64_t>(missing, std::numeric_limits<int64_t>::max()));
    }
    return out;
  }

 private:
  static std::size_t slot(int64_t counter) { return static_cast<std::size_t>(static_cast<uint64_t>(counter) % kWindow); }
  void mark(int64_t c) { bits_[slot(c) / 64] |= uint64_t{1} << (slot(c) % 64); }
  void unmark(int64_t c) { bits_[slot(c) / 64] &= ~(uint64_t{1} << (slot(c) % 64)); }
  bool marked(int64_t c) const { return (bits_[slot(c) / 64] >> (slot(c) % 64)) & 1U; }

  WriterInfo info_;
  int64_t distinct_ = 0;
  std::array<uint64_t, kWindow / 64> bits_{};
};

//! The writer tracks of every channel, bounded by kMaxInfoWriters; looked up by (channel, writer)
//! with a last-hit cache per channel (most channels have one writer).
class WriterTable {
 public:
  //! The track of `writer` on channel record `k`, nullptr when the table is full.
  WriterTrack* find_or_add(std::size_t k, const std::string& channel, int64_t writer) {
    if (k >= last_.size()) last_.resize(k + 1, kNone);
    std::size_t& hit = last_[k];
    if (hit != kNone && keys_[hit].second == writer) return &tracks_[hit];
    if (const auto it = index_.find({k, writer}); it != index_.end()) {
      hit = it->second;
      return &tracks_[hit];
    }
    if (tracks_.size() >= kMaxInfoWriters) return nullptr;
    WriterInfo info;
    info.channel = channel;
    info.writer = writer;
    tracks_.emplace_back(std::move(info));
    keys_.emplace_back(k, writer);
    index_.emplace(keys_.back(), tracks_.size() - 1);
    return &tracks_[hit = tracks_.size() - 1];
  }
  const std::vector<WriterTrack>& tracks() const { return tracks_; }
  const std::vector<std::pair<std::size_t, int64_t>>& keys() const { return keys_; }

 private:
  static constexpr std::size_t kNone = static_cast<std::size_t>(-1);
  std::vector<WriterTrack> tracks_;
  std::vector<std::pair<std::size_t, int64_t>> keys_;
  std::map<std::pair<std::size_t, int64_t>, std::size_t> index_;
  std::vector<std::size_t> last_;
};

std::string writer_text(int64_t writer) { return writer == 0 ? "unsigned" : service::writer_name(writer); }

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

std::vector<const WriterInfo*> LogInfo::writers_of(const std::string& name) const {
  std::vector<const WriterInfo*> out;
  for (const WriterInfo& w : writers) {
    if (w.channel == name) out.push_back(&w);
  }
  return out;
}

std::optional<service::SessionNonce> recording_session(const std::string& recording, const std::string& session_flag,
                                                       std::string* source) {
  auto said = [&](const std::string& what) {
    if (source != nullptr) *source = what;
  };
  said("");
  if (!session_flag.empty()) {
    said("--session");
    return service::parse_session(session_flag, "--session");
  }
  if (!recording.empty()) {
    const std::string file = service::session_file_for(recording);
    if (auto session = service::read_session_file(file)) {
      said(file);
      return session;
    }
  }
  auto session = service::resolve_session("");
  if (session) said(std::string("$") + service::kSessionEnv);
  return session;
}

service::BusKey recording_key(const std::string& recording, const std::string& session_flag, std::string* note) {
  std::string source;
  const std::optional<service::SessionNonce> session = recording_session(recording, session_flag, &source);
  const std::string path = service::resolve_key_path("");
  const service::BusKey key = service::load_bus_key("", session);
  if (note != nullptr) {
    *note = path + " (fingerprint " + service::key_fingerprint(key, session) + ")" +
            (source.empty() ? std::string(", no session") : ", session from " + source);
  }
  return key;
}

InfoKey find_info_key(const std::string& flag, const std::string& recording, const std::string& session_flag) {
  const std::string path = service::resolve_key_path(flag);
  const char* env = std::getenv("TROCAR_KEY_FILE");
  const bool named = !flag.empty() || (env != nullptr && env[0] != '\0');
  std::error_code ec;
  if (!named && !std::filesystem::exists(path, ec)) {
    return {nullptr, "no key at " + path + " (name one with --key-file or TROCAR_KEY_FILE)"};
  }
  try {
    std::string source;
    const std::optional<service::SessionNonce> session = recording_session(recording, session_flag, &source);
    auto key = std::make_shared<const service::BusKey>(service::load_bus_key(flag, session));
    return {key, path + " (fingerprint " + service::key_fingerprint(*key, session) + ")" +
                     (source.empty() ? std::string() : ", session from " + source)};
  } catch (const Error& e) {
    return {nullptr, e.what()};
  }
}

LogInfo analyze_log(const std::string& path, const ProgressFn& progress, const InfoKey& key) {
  LogReader reader(path);
  LogInfo info;
  info.path = path;
  info.file_size = reader.file_size();
  info.macs_checked = key.key != nullptr;
  info.key_note = key.note;
  ChannelTable<ChannelInfo> table(kMaxInfoChannels);
  WriterTable writers;
  std::map<int64_t, std::string> services;  // writer id -> heartbeat_t.service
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
    // Who wrote it: the auth tail, trusted only once the key confirms it (a key-less sender can
    // claim any writer id and counter; those must not disturb the real writer's order).
    const std::optional<service::AuthTail> tail = service::read_auth_tail(ev.data, ev.size);
    const bool is_signed = tail && tail->writer != 0;
    bool trusted = true;
    if (!is_signed) {
      ++c.unsigned_messages;
    } else if (key.key && !service::mac_valid(*key.key, ev.channel, ev.data, ev.size)) {
      trusted = false;
      if (c.bad_mac++ == 0) {
        c.first_bad_mac = "event index " + std::to_string(ev.index) + " (byte offset " + std::to_string(ev.offset) +
                          "): claims writer " + service::writer_name(tail->writer) + " counter " +
                          std::to_string(tail->counter);
      }
    }
    const int64_t writer = is_signed ? tail->writer : 0;
    int64_t seq = INT64_MIN;
    DecodeError error = DecodeError::kNone;
    with_type(type, [&]<typename T>(std::type_identity<T>) {
      T& msg = std::get<T>(messages);
      error = decode_checked(ev.data, ev.size, msg, &why);
      if (error != DecodeError::kNone) return;
      seq = msg.seq;
      if constexpr (std::is_same_v<T, heartbeat_t>) {
        if (is_signed && trusted) {  // a writer id this pass trusts: names it on every channel
          if (services.size() < kMaxInfoWriters || services.count(writer) != 0) services[writer] = msg.service;
        }
      }
    });
    if (error != DecodeError::kNone) {
      ++c.decode_errors;
      ++info.decode_errors;
      if (c.first_decode_error.empty()) {
        c.first_decode_error = std::string(to_string(error)) + " at event index " + std::to_string(ev.index) +
                               " (byte offset " + std::to_string(ev.offset) + "): " + why;
      }
    }
    if (!trusted) continue;                        // bad MAC: in no writer's order
    if (!is_signed && seq == INT64_MIN) continue;  // unsigned and undecodable: no order
    WriterTrack* track = writers.find_or_add(k, c.channel, writer);
    if (track == nullptr) {
      ++info.writer_overflow_events;
      continue;
    }
    track->add(is_signed ? tail->counter : seq, ev.utime);
  }
  info.events = counts.events;
  info.overflow_events = counts.overflow;
  info.first_utime = counts.first_utime;
  info.last_utime = counts.last_utime;
  for (std::size_t i = 0; i < writers.tracks().size(); ++i) {
    WriterInfo w = writers.tracks()[i].finish();
    ChannelInfo& c = table.at(writers.keys()[i].first);
    if (w.writer != 0) ++c.writers;
    c.seq_gaps += w.gaps;
    c.seq_missing += w.missing;
    c.duplicates += w.duplicates;
    c.late += w.late;
    if (const auto it = services.find(w.writer); it != services.end() && w.writer != 0) w.service = it->second;
    info.writers.push_back(std::move(w));
  }
  info.channels = table.take();
  for (const ChannelInfo& c : info.channels) {
    info.unsigned_messages += c.unsigned_messages;
    info.bad_mac += c.bad_mac;
  }
  std::sort(info.channels.begin(), info.channels.end(),
            [](const ChannelInfo& a, const ChannelInfo& b) { return a.channel < b.channel; });
  std::stable_sort(info.writers.begin(), info.writers.end(), [](const WriterInfo& a, const WriterInfo& b) {
    return std::tie(a.channel, a.first_utime) < std::tie(b.channel, b.first_utime);
  });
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
  if (info.macs_checked) {
    out << "MACs      checked with " << info.key_note << ": " << info.unsigned_messages + info.bad_mac
        << " message(s) without a valid MAC (" << info.unsigned_messages << " unsigned, " << info.bad_mac
        << " bad MAC)\n";
  } else {
    out << "MACs      NOT checked (" << info.key_note << "); " << info.unsigned_messages
        << " unsigned message(s); writer ids below are as claimed\n";
  }
  if (info.overflow_events > 0) {
    out << "          " << info.overflow_events << " event(s) on channels beyond the first " << kMaxInfoChannels
        << " (not listed)\n";
  }
  if (info.writer_overflow_events > 0) {
    out << "          " << info.writer_overflow_events << " message(s) of writers beyond the first "
        << kMaxInfoWriters << " (not ordered)\n";
  }
  out << "\n";
  std::size_t width = 7;
  for (const ChannelInfo& c : info.channels) width = std::max(width, c.channel.size());
  // gaps, missing, dup and late are counted per writer (auth.counter) and summed per channel.
  out << std::left << std::setw(static_cast<int>(width)) << "channel" << "  " << std::setw(22) << "type" << std::right
      << std::setw(9) << "count" << std::setw(10) << "rate Hz" << std::setw(11) << "max gap s" << std::setw(9)
      << "writers" << std::setw(7) << "gaps" << std::setw(9) << "missing" << std::setw(6) << "dup" << std::setw(6)
      << "late" << std::setw(10) << "unsigned" << std::setw(9) << "bad MAC" << std::setw(8) << "errors"
      << std::setw(10) << "KB" << "\n";
  for (const ChannelInfo& c : info.channels) {
    out << std::left << std::setw(static_cast<int>(width)) << c.channel << "  " << std::setw(22) << type_name(c.type)
        << std::right << std::setw(9) << c.count << std::setw(10) << seconds(c.rate_hz(), 2) << std::setw(11)
        << seconds(c.max_gap_s) << std::setw(9) << c.writers << std::setw(7) << c.seq_gaps << std::setw(9)
        << c.seq_missing << std::setw(6) << c.duplicates << std::setw(6) << c.late << std::setw(10)
        << c.unsigned_messages << std::setw(9) << (info.macs_checked ? std::to_string(c.bad_mac) : "-")
        << std::setw(8) << c.decode_errors << std::setw(10) << seconds(static_cast<double>(c.bytes) / 1024.0, 1)
        << "\n";
  }
  if (!info.writers.empty()) {
    // A writer is one process (a restart is a new id); its counter is +1 per message on a channel.
    constexpr std::size_t kListed = 16;  // per channel; the busiest first when there are more
    out << "\nwriters (auth.writer; gaps, missing, dup and late in its auth.counter, +1 per message; "
           "unsigned: by seq)\n";
    std::size_t service_width = 7;
    for (const WriterInfo& w : info.writers) service_width = std::max(service_width, w.service.size());
    out << "  " << std::left << std::setw(static_cast<int>(width)) << "channel" << "  " << std::setw(18) << "writer"
        << std::setw(static_cast<int>(service_width) + 2) << "service" << std::right << std::setw(9) << "count"
        << "  " << std::left << std::setw(22) << "counters" << std::right << std::setw(7) << "gaps" << std::setw(9)
        << "missing" << std::setw(6) << "dup" << std::setw(6) << "late" << std::setw(10) << "first s"
        << std::setw(10) << "last s" << "\n";
    for (const ChannelInfo& c : info.channels) {
      std::vector<const WriterInfo*> list = info.writers_of(c.channel);
      if (list.empty()) continue;
      const std::size_t more = list.size() > kListed ? list.size() - kListed : 0;
      if (more > 0) {
        std::stable_sort(list.begin(), list.end(),
                         [](const WriterInfo* a, const WriterInfo* b) { return a->count > b->count; });
        list.resize(kListed);
      }
      for (const WriterInfo* w : list) {
        const std::string counters = (w->writer == 0 ? "seq " : "") + std::to_string(w->first_counter) + ".." +
                                     std::to_string(w->last_counter);
        out << "  " << std::left << std::setw(static_cast<int>(width)) << c.channel << "  " << std::setw(18)
            << writer_text(w->writer) << std::setw(static_cast<int>(service_width) + 2)
            << (w->service.empty() ? "-" : w->service) << std::right << std::setw(9) << w->count << "  "
            << std::left << std::setw(22) << counters << std::right << std::setw(7) << w->gaps << std::setw(9)
            << w->missing << std::setw(6) << w->duplicates << std::setw(6) << w->late << std::setw(10)
            << seconds(1e-6 * static_cast<double>(w->first_utime - info.first_utime)) << std::setw(10)
            << seconds(1e-6 * static_cast<double>(w->last_utime - info.first_utime)) << "\n";
      }
      if (more > 0) out << "  " << c.channel << ": ... and " << more << " more writer(s)\n";
    }
  }
  bool header = false;
  for (const ChannelInfo& c : info.channels) {
    if (c.first_bad_mac.empty()) continue;
    if (!header) out << "\nbad MACs (sent without the key, with another key, or altered):\n";
    header = true;
    out << "  " << c.channel << ": " << c.bad_mac << ", first at " << c.first_bad_mac << "\n";
  }
  header = false;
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
                        {"writers", c.writers},
                        {"seq_gaps", c.seq_gaps},
                        {"seq_missing", c.seq_missing},
                        {"duplicates", c.duplicates},
                        {"late", c.late},
                        {"unsigned", c.unsigned_messages},
                        {"bad_mac", info.macs_checked ? nlohmann::json(c.bad_mac) : nlohmann::json(nullptr)},
                        {"first_bad_mac", c.first_bad_mac},
                        {"decode_errors", c.decode_errors},
                        {"other_types", c.other_types},
                        {"first_decode_error", c.first_decode_error}});
  }
  nlohmann::json writers = nlohmann::json::array();
  for (const WriterInfo& w : info.writers) {
    writers.push_back({{"channel", w.channel},
                       {"writer", writer_text(w.writer)},
                       {"service", w.service},
                       {"count", w.count},
                       {"first_counter", w.first_counter},
                       {"last_counter", w.last_counter},
                       {"gaps", w.gaps},
                       {"missing", w.missing},
                       {"duplicates", w.duplicates},
                       {"late", w.late},
                       {"first_s", 1e-6 * static_cast<double>(w.first_utime - info.first_utime)},
                       {"last_s", 1e-6 * static_cast<double>(w.last_utime - info.first_utime)}});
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
                            {"macs_checked", info.macs_checked},
                            {"key", info.key_note},
                            {"unsigned", info.unsigned_messages},
                            {"bad_mac", info.macs_checked ? nlohmann::json(info.bad_mac) : nlohmann::json(nullptr)},
                            {"channels", channels},
                            {"writers", writers},
                            {"unknown_type_events", info.unknown_type_events},
                            {"overflow_events", info.overflow_events},
                            {"writer_overflow_events", info.writer_overflow_events},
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
