#pragma once

// A recording read into columns: one table per channel, one column per field of its message type
// (the field visitors of trocar/log_types.hpp, the same walk as `trocar log export`), with the
// event's log time first. The Python module turns each column into one numpy array; no CSV and no
// text in between.

#include <cstdint>
#include <string>
#include <vector>

namespace trocar::python {

//! One field of one channel, every row of it.
struct Column {
  //! What the column holds.
  enum class Kind { kFloat, kInt, kBool, kText, kFixed, kList, kTextList };
  std::string name;  //!< field name as in the .lcm file (auth_writer, auth_counter for auth_t) [-]
  Kind kind = Kind::kFloat;
  std::vector<double> floats;         //!< kFloat, kFixed, kList values, row after row
  std::vector<int64_t> ints;          //!< kInt and kBool values, one per row
  std::vector<std::string> texts;     //!< kText: one per row; kTextList: every item, row after row
  std::vector<int64_t> offsets{0};    //!< kList, kTextList: row k holds items [offsets[k], offsets[k+1])
  int width = 0;                      //!< kFixed: values per row [-]
};

//! Every decoded message of one channel.
struct ChannelColumns {
  std::string channel;        //!< LCM channel name
  std::string type;           //!< trocar type name, e.g. trocar.joint_state_t
  int64_t rows = 0;           //!< messages decoded [count]
  std::vector<int64_t> log_utime;  //!< lcm-logger's receive time of each message [us since the epoch]
  std::vector<Column> columns;     //!< in the field order of the type
  int64_t decode_errors = 0;       //!< messages of this channel that failed to decode, or of another type [count]
};

//! A whole recording read into columns.
struct LogColumns {
  std::vector<ChannelColumns> channels;  //!< in order of first appearance
  int64_t events = 0;                    //!< events read [count]
  int64_t first_utime = 0;               //!< log time of the first event [us since the epoch]
  int64_t unknown = 0;                   //!< events whose payload is no trocar type [count]
  int64_t damage_count = 0;              //!< damaged regions skipped by the reader [count]
};

//! Reads `path` (an lcm-logger file); `channels` non-empty keeps only those channels.
//! @throw trocar::Error naming the path when it cannot be read.
LogColumns read_log_columns(const std::string& path, const std::vector<std::string>& channels);

}  // namespace trocar::python
