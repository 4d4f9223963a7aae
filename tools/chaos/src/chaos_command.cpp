#include "trocar/chaos/chaos_command.hpp"

#include <CLI/CLI.hpp>

#include <filesystem>
#include <ostream>
#include <sstream>
#include <string>
#include <vector>

#include "trocar/chaos/campaign.hpp"
#include "trocar/error.hpp"

namespace trocar::chaos {

struct ChaosCommand::Impl {
  CLI::App* command = nullptr;
  CLI::Option* duration = nullptr;
  ChaosOptions options;
  std::vector<std::string> faults;
  std::string faketime;
  std::string clock_steps;
};

ChaosCommand::ChaosCommand(CLI::App& app, const char* source_dir) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  ChaosOptions& o = m.options;
  o.system.scenario = std::string(source_dir) + "/config/scenarios/report.yaml";
  o.system.calibration = std::string(source_dir) + "/config/calibration/lab_arm.yaml";
  m.command = app.add_subcommand(
      "chaos",
      "Seeded fault campaign on the running system: kill -9 and restart, SIGSTOP/SIGCONT, datagram loss, "
      "duplication, reordering and delay (a relay between two buses), wall-clock steps (libfaketime), line noise "
      "and unplugging (firmware-sim); clears stops as the operator, records both buses and runs `trocar log "
      "check` on the recordings (docs/reliability.md)");
  CLI::App* c = m.command;
  c->add_option("--seed", o.seed, "seed of every random choice")->required();
  m.duration = c->add_option("--duration", o.duration, "inject faults for this long [s] (default 60, 0 with --passes)");
  c->add_option("--passes", o.passes,
                "end once this many scenario passes ended and --duration passed (0 = by --duration only)")
      ->capture_default_str();
  c->add_option_function<std::string>(
       "--arm-backend", [&o](const std::string& v) { o.system.backend = launch::parse_arm_backend(v); },
       "sim (trocar-arm-sim) or firmware-sim (trocar-bridge + the firmware in simavr)")
      ->check(CLI::IsMember({"sim", "firmware-sim"}))
      ->default_str("sim");
  c->add_option("--out", o.out_dir, "directory for chaos.json, the recordings and run/ (logs)")->capture_default_str();
  c->add_option("--report-md", o.report_md, "write the figures into this Markdown file (a block per backend and seed)");
  c->add_option("--faults", m.faults,
                "fault kinds, comma-separated (kill, stop-cont, loss, duplicate, reorder, delay, clock-step, "
                "line-noise, unplug) or none; default: every kind the backend supports")
      ->delimiter(',');
  c->add_option("--faketime", m.faketime,
                "services under libfaketime, comma-separated (default with clock-step: every LCM service)");
  c->add_option("--clock-steps", m.clock_steps,
                "fixed wall-clock steps [s], comma-separated, one 1 s into each RCM move in turn (e.g. -10,-0.15,10)");
  c->add_option("--libfaketime", o.libfaketime, "libfaketime.so.1 (default: Debian's)");
  c->add_option("--scenario", o.system.scenario, "scenario YAML")->check(CLI::ExistingFile)->capture_default_str();
  c->add_option("--arm", o.system.arm, "arm YAML replacing the scenario's")->check(CLI::ExistingFile);
  c->add_option("--firmware-elf", o.system.firmware_elf, "firmware-sim: firmware ELF (default: the build's Uno ELF)");
  c->add_option("--calibration", o.system.calibration, "firmware-sim: servo calibration YAML")->capture_default_str();
  c->add_option("--bin-dir", o.system.bin_dir, "where the service executables are (default: beside trocar)");
  c->add_flag_callback(
      "--no-realtime", [&o] { o.system.realtime = false; },
      "run the control loops at normal priority (default: SCHED_FIFO 20 when allowed)");
}

ChaosCommand::~ChaosCommand() = default;

bool ChaosCommand::parsed() const { return impl_->command->parsed(); }

int ChaosCommand::run(int argc, char** argv, std::ostream& out) {
  Impl& m = *impl_;
  ChaosOptions o = m.options;
  if (o.passes > 0 && m.duration->count() == 0) o.duration = 0.0;  // --passes alone: those passes, no more
  for (const std::string& f : m.faults) {
    if (f == "none") {
      o.no_faults = true;
    } else {
      o.faults.push_back(parse_fault_kind(f));
    }
  }
  if (o.no_faults && !o.faults.empty())
    throw ConfigError("chaos: --faults none with other kinds: expected one or the other");
  std::stringstream services(m.faketime);
  for (std::string s; std::getline(services, s, ',');) {
    if (!s.empty()) o.faketime.push_back(s);
  }
  std::stringstream steps(m.clock_steps);
  for (std::string s; std::getline(steps, s, ',');) {
    try {
      std::size_t used = 0;
      o.clock_steps.push_back(std::stod(s, &used));
      if (used != s.size()) throw std::invalid_argument(s);
    } catch (const std::exception&) {
      throw InvalidArgument("chaos: --clock-steps value '" + s + "': expected a number of seconds");
    }
  }
  // The report's label: the command without where it writes, so that a rerun replaces its block.
  std::ostringstream command, label;
  command << "trocar";
  label << "trocar";
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const std::string quoted = arg.find_first_of(" \t'\"") == std::string::npos ? arg : "'" + arg + "'";
    command << " " << quoted;
    const bool where = arg == "--out" || arg == "--report-md";
    if (where && i + 1 < argc) {
      command << " " << argv[++i];
    } else if (arg.rfind("--out=", 0) != 0 && arg.rfind("--report-md=", 0) != 0) {
      label << " " << quoted;
    }
  }
  o.command_line = command.str();
  o.report_label = label.str();
  return run_chaos(o, out);
}

}  // namespace trocar::chaos
