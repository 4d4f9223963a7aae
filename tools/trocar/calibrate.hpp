#pragma once

// `trocar calibrate`: jog each servo over the bridge protocol directly on a port (no LCM, the bridge
// must not be running), set zero, direction and limits, write a calibration file
// (docs/hardware.md, "Calibration"). Keys from a raw terminal, or one command per line otherwise.

#include <iosfwd>
#include <string>

namespace CLI {
class App;
}  // namespace CLI

namespace trocar {

//! Flags of `trocar calibrate`.
struct CalibrateOptions {
  std::string port;                //!< device, pty or symlink (required)
  std::string transport = "auto";  //!< termios, serialport or auto (as trocar-bridge)
  int baud = 115200;               //!< line speed [baud]
  std::string from;                //!< starting calibration (gains, names, start values)
  std::string out;                 //!< calibration file to write (required)
  int step_us = 10;                //!< initial jog step [µs]
};

//! Runs the session; `in` is read raw key by key when it is a terminal (stdin), else line by line.
//! Returns 0 after `w` wrote the file, 1 when quit without writing or the firmware faulted.
//! @throw trocar::Error when the port cannot be opened, the firmware does not answer, or the file
//! cannot be written.
int run_calibrate(const CalibrateOptions& options, std::istream& in, std::ostream& out);

//! Adds the `calibrate` subcommand to `app`; it runs run_calibrate() from its callback and ends the
//! parse with its exit code (CLI::RuntimeError), so main() needs this one call.
CLI::App* add_calibrate_command(CLI::App& app, CalibrateOptions& options, const std::string& default_from);

}  // namespace trocar
