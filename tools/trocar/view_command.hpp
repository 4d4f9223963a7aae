#pragma once

// `trocar view` (the live 3-D view in the browser) and `trocar log view RECORDING -o run.html`
// (a replay in one self-contained HTML file); docs/view.md. The work is in tools/view.

#include <CLI/CLI.hpp>
#include <memory>
#include <ostream>

namespace trocar {

//! Adds `view` to `app` and `view` to its `log` subcommand (which must exist already).
class ViewCommand {
 public:
  explicit ViewCommand(CLI::App& app);
  ~ViewCommand();
  ViewCommand(const ViewCommand&) = delete;
  ViewCommand& operator=(const ViewCommand&) = delete;

  //! True when `trocar view` or `trocar log view` was given.
  bool parsed() const;
  //! Runs what was parsed; returns the exit code. @throw trocar::Error on bad flags or I/O.
  int run(std::ostream& out);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace trocar
