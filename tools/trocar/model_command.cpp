#include "model_command.hpp"

#include <fstream>

#include "trocar/arm_model.hpp"
#include "trocar/error.hpp"
#include "trocar/urdf_model.hpp"

namespace trocar {
namespace {

void write_file(const std::string& path, const std::string& text) {
  std::ofstream file(path);
  file << text;
  if (!file.flush()) throw Error("trocar model export-urdf: cannot write " + path);
}

}  // namespace

int run_model_export_urdf(const ModelExportOptions& options, std::ostream& out) {
  const UrdfExport exported = export_urdf(load_arm_model(options.arm));
  if (options.out.empty()) {
    out << exported.urdf;
    return 0;
  }
  const std::string side = urdf_side_file_path(options.out);
  write_file(options.out, exported.urdf);
  write_file(side, exported.side_file);
  out << "wrote " << options.out << " and its side file " << side << '\n';
  return 0;
}

CLI::App* add_model_command(CLI::App& app, ModelExportOptions& options) {
  auto* model = app.add_subcommand("model", "Arm model files (docs/arm_models.md)");
  model->require_subcommand(1);
  auto* cmd = model->add_subcommand("export-urdf",
                                    "Write the URDF of an arm model: one link per DH frame, collision cylinders of "
                                    "the link radii, the tool as a fixed joint to a tool_tip link");
  cmd->add_option("ARM", options.arm, "arm model (config/arms/*.yaml)")->required()->check(CLI::ExistingFile);
  cmd->add_option("-o,--out", options.out, "URDF to write (its .trocar.yaml side file beside it); default: stdout");
  return cmd;
}

}  // namespace trocar
