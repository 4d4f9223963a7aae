#pragma once

// `trocar log info|export|plot|reanalyze`: offline tools for lcm-logger recordings (docs/logs.md).
// LogCommand registers the subcommands on the CLI11 app and runs the one that was parsed.

#include <iosfwd>
#include <memory>
#include <string>

namespace CLI {
class App;
}

namespace trocar {

//! The `trocar log` subcommand tree and its options.
class LogCommand {
 public:
  //! Adds `log` and its subcommands to `app`.
  explicit LogCommand(CLI::App& app);
  ~LogCommand();
  LogCommand(const LogCommand&) = delete;
  LogCommand& operator=(const LogCommand&) = delete;

  //! True when `trocar log ...` was on the command line.
  bool parsed() const;
  //! Runs the parsed subcommand: 0 success, 1 the log has damage or undecodable messages (everything
  //! readable was still processed), 2 setup error. @throw trocar::Error on setup errors.
  int run(std::ostream& out, std::ostream& err);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace trocar
