#pragma once

// `trocar model export-urdf ARM.yaml [-o FILE.urdf]`: the URDF of a DH arm (docs/arm_models.md,
// "URDF arms"); the conversion is trocar::export_urdf() in common/model.

#include <CLI/CLI.hpp>
#include <ostream>
#include <string>

namespace trocar {

//! Flags of `trocar model export-urdf`.
struct ModelExportOptions {
  std::string arm;  //!< arm model to export (YAML, or a URDF: it is re-written as trocar reads it)
  std::string out;  //!< URDF to write, its side file beside it; empty: the URDF to stdout
};

//! Writes the URDF of `options.arm` (and, with `out`, its `.trocar.yaml` side file); returns the exit code.
//! @throw ConfigError for a bad arm file, Error when a file cannot be written.
int run_model_export_urdf(const ModelExportOptions& options, std::ostream& out);

//! Adds `model export-urdf` to `app`; returns that subcommand (main() runs it when it was parsed).
CLI::App* add_model_command(CLI::App& app, ModelExportOptions& options);

}  // namespace trocar
