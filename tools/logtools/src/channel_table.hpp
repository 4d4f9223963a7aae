#pragma once

// Private helpers of the log tools: a small channel → record table looked up by string_view
// without allocating (a log has tens of channels, so a linear scan with a last-hit cache wins),
// and one reusable instance of every message type for decoding into.

#include <cstddef>
#include <string>
#include <string_view>
#include <tuple>
#include <vector>

#include "trocar/log_types.hpp"

namespace trocar::log {

//! One decoded message of every type, reused across events so their arrays keep their capacity.
using MessageSet = TypeList;

//! Records of type R keyed by channel name.
template <typename R>
class ChannelTable {
 public:
  //! Index of `channel`, appending a default R (and setting `created`) when it is new.
  std::size_t find_or_add(std::string_view channel, bool& created) {
    created = false;
    if (last_ < names_.size() && names_[last_] == channel) return last_;
    for (std::size_t i = 0; i < names_.size(); ++i) {
      if (names_[i] == channel) return last_ = i;
    }
    names_.emplace_back(channel);
    records_.emplace_back();
    created = true;
    return last_ = names_.size() - 1;
  }
  //! Record `i`.
  R& at(std::size_t i) { return records_[i]; }
  //! Channel name of record `i`.
  const std::string& name(std::size_t i) const { return names_[i]; }
  //! Number of channels.
  std::size_t size() const { return records_.size(); }
  //! Moves the records out.
  std::vector<R> take() { return std::move(records_); }

 private:
  std::vector<std::string> names_;
  std::vector<R> records_;
  std::size_t last_ = 0;
};

}  // namespace trocar::log
