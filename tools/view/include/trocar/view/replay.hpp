#pragma once

// `trocar log view RECORDING -o run.html`: one self-contained HTML file that replays a recording
// with the live page's scene and plots and a timeline (docs/view.md).

#include <cstdint>
#include <ostream>
#include <string>

namespace trocar::view {

//! How a recording becomes a replay.
struct ReplayOptions {
  std::string recording;       //!< lcm-logger file
  std::string output;          //!< the HTML file written
  std::string channel_prefix;  //!< prefix of the channel names in the recording
  double frame_rate = 25.0;    //!< frames kept per second of recording (decimation) [Hz]
};

//! What was written.
struct ReplayReport {
  int64_t events = 0;     //!< messages read [count]
  int64_t frames = 0;     //!< frames in the file [count]
  int64_t steps = 0;      //!< step boundaries marked [count]
  double duration = 0.0;  //!< recording length [s]
  int64_t bytes = 0;      //!< size of the file [bytes]
};

//! The replay's data object (model, frames, steps, duration) as JSON, from a recording.
//! @throw trocar::Error when the recording cannot be read or has no arm model and no joint state.
std::string replay_json(const ReplayOptions& options, ReplayReport* report = nullptr);

//! Writes options.output; @throw trocar::Error naming the file when it cannot be written.
ReplayReport write_replay(const ReplayOptions& options);

}  // namespace trocar::view
