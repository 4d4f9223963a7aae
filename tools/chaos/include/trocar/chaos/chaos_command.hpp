#pragma once

// `trocar chaos`: registers the subcommand and its flags on the CLI11 app and runs the campaign
// (campaign.hpp) when it was parsed.

#include <iosfwd>
#include <memory>

namespace CLI {
class App;
}

namespace trocar::chaos {

//! The `trocar chaos` subcommand.
class ChaosCommand {
 public:
  //! Adds `chaos` to `app`; `source_dir` gives the default scenario and calibration.
  ChaosCommand(CLI::App& app, const char* source_dir);
  ~ChaosCommand();
  ChaosCommand(const ChaosCommand&) = delete;
  ChaosCommand& operator=(const ChaosCommand&) = delete;

  //! True when `trocar chaos ...` was on the command line.
  bool parsed() const;
  //! Runs the campaign (run_chaos); `argc`/`argv` are written into the report as the command.
  //! Returns 0 with zero violations over checked recordings, 1 otherwise.
  //! @throw trocar::Error on a setup error.
  int run(int argc, char** argv, std::ostream& out);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace trocar::chaos
