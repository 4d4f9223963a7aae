#pragma once

// `trocar log info|export|plot|reanalyze|check`: offline tools for lcm-logger recordings (docs/logs.md).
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
  //! readable was still processed; `check`: an invariant is broken), 2 setup error (`check`: the
  //! recording cannot be checked). @throw trocar::Error on setup errors.
  int run(std::ostream& out, std::ostream& err);

 private:
  struct Impl;
  static void add_check(Impl& m);
  static int run_check(Impl& m, std::ostream& out, std::ostream& err);
  static int run_export(Impl& m, std::ostream& out, std::ostream& err);
  std::unique_ptr<Impl> impl_;
};

//! `trocar demo`'s last step: checks its recording `log` with the arm at `arm_path` and the bus key
//! (resolve_key_path), prints the verdict on `out`, and adds "log_check" (verdict, counts, first
//! violation) to the JSON object `summary_json`. Returns the exit code of `trocar log check`
//! (0 pass, 1 violation, 2 cannot check); never throws (a setup problem is a 2 with its reason).
int check_demo_recording(const std::string& log, const std::string& arm_path, std::string& summary_json,
                         std::ostream& out);

//! `trocar demo` of a hands-on scenario: the figures of `trocar log hands-on` from its recording
//! `log`, printed on `out` and added as "hands_on" to the JSON object `summary_json`. Returns 0
//! passive, 1 a passivity violation, 2 no HANDS_ON in the recording (nothing printed or added) or
//! an unreadable one; never throws.
int add_hands_on_figures(const std::string& log, std::string& summary_json, std::ostream& out);

}  // namespace trocar
