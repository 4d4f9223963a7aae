#pragma once

// Private helpers of the log tools: a channel → record table looked up by string_view without
// allocating (a last-hit cache, then an ordered index), bounded in size, and one reusable instance
// of every message type for decoding into.

#include <cstddef>
#include <functional>
#include <map>
#include <string>
#include <string_view>
#include <tuple>
#include <vector>

#include "trocar/log_info.hpp"
#include "trocar/log_reader.hpp"
#include "trocar/log_types.hpp"

namespace trocar::log {

//! One decoded message of every type, reused across events so their arrays keep their capacity.
using MessageSet = TypeList;

//! Records of type R keyed by channel name, at most `max_channels` of them: a crafted file with
//! millions of channel names must cost neither quadratic time nor unbounded memory.
template <typename R>
class ChannelTable {
 public:
  //! Returned by find_or_add() for a new channel when the table is full.
  static constexpr std::size_t kFull = static_cast<std::size_t>(-1);

  //! A table that holds at most `max_channels` channels.
  explicit ChannelTable(std::size_t max_channels = 1024) : max_(max_channels) {}

  //! Index of `channel`, appending a default R (and setting `created`) when it is new; kFull when
  //! it is new and the table already holds max_channels.
  std::size_t find_or_add(std::string_view channel, bool& created) {
    created = false;
    if (last_ < names_.size() && names_[last_] == channel) return last_;
    if (const auto it = index_.find(channel); it != index_.end()) return last_ = it->second;
    if (names_.size() >= max_) return kFull;
    names_.emplace_back(channel);
    records_.emplace_back();
    index_.emplace(names_.back(), names_.size() - 1);
    created = true;
    return last_ = names_.size() - 1;
  }
  //! Record `i`.
  R& at(std::size_t i) { return records_[i]; }
  //! Channel name of record `i`.
  const std::string& name(std::size_t i) const { return names_[i]; }
  //! Number of channels.
  std::size_t size() const { return records_.size(); }
  //! Most channels the table holds.
  std::size_t max_channels() const { return max_; }
  //! Moves the records out.
  std::vector<R> take() { return std::move(records_); }

 private:
  std::size_t max_;
  std::vector<std::string> names_;
  std::vector<R> records_;
  std::map<std::string, std::size_t, std::less<>> index_;  // heterogeneous: found by string_view
  std::size_t last_ = 0;
};

//! What a pass over a log counted: every event read (those skipped included) and its times.
struct PassCounts {
  int64_t events = 0;       //!< events read [count]
  int64_t overflow = 0;     //!< events of channels the full table had no room for, skipped [count]
  int64_t first_utime = 0;  //!< log time of the first event [us]
  int64_t last_utime = 0;   //!< log time of the last event [us]
};

//! Where the event next_channel_event() read belongs.
struct ChannelEvent {
  TypeId type = kUnknownType;  //!< trocar type of the payload, kUnknownType when none
  std::size_t index = 0;       //!< record of the event's channel in the table
  bool created = false;        //!< the channel was first seen at this event
};

//! Reads the next event of `reader` whose channel has, or now gets, a record in `table`; events of
//! channels the full table has no room for are counted and skipped. Calls `progress` every 16384
//! events. False at the end of the log.
template <typename R>
bool next_channel_event(LogReader& reader, ChannelTable<R>& table, const ProgressFn& progress, LogEvent& ev,
                        ChannelEvent& where, PassCounts& counts) {
  while (reader.next(ev)) {
    if (counts.events == 0) counts.first_utime = ev.utime;
    counts.last_utime = ev.utime;
    ++counts.events;
    if (progress && (counts.events & 0x3FFF) == 0) progress(reader.offset(), reader.file_size(), counts.events);
    where.type = find_type(ev.data, ev.size);
    where.index = table.find_or_add(ev.channel, where.created);
    if (where.index != ChannelTable<R>::kFull) return true;
    ++counts.overflow;
  }
  return false;
}

}  // namespace trocar::log
