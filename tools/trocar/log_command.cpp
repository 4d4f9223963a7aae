#include "log_command.hpp"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <iomanip>
#include <iostream>
#include <ostream>
#include <sstream>

#include "log_plot.hpp"
#include "trocar/arm_model.hpp"
#include "trocar/error.hpp"
#include "trocar/hands_on_report.hpp"
#include "trocar/log_check.hpp"
#include "trocar/log_export.hpp"
#include "trocar/log_info.hpp"
#include "trocar/mcap_export.hpp"

namespace trocar {

struct LogCommand::Impl {
  CLI::App* log = nullptr;
  CLI::App* info = nullptr;
  CLI::App* export_ = nullptr;
  CLI::App* plot = nullptr;
  CLI::App* reanalyze = nullptr;
  CLI::App* check = nullptr;
  CLI::App* hands_on = nullptr;
  std::string arm;
  log::CheckConfig check_config;
  std::string file;
  bool json = false;
  bool quiet = false;
  std::string out_dir;
  std::string format = "csv";  //!< --format of export: csv or mcap
  std::string session;  //!< --session of info/check: the recording's bus session
  LogPlotOptions plot_options;
  ReanalyzeOptions reanalyze_options;
};

LogCommand::LogCommand(CLI::App& app) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.log = app.add_subcommand("log", "Offline tools for lcm-logger recordings: info, export (CSV), plot, reanalyze");
  m.log->require_subcommand(1);

  m.info = m.log->add_subcommand("info", "Channels, types, counts, rates, duration, gaps, decode errors and "
                                         "damaged regions of a log");
  m.info->add_option("file", m.file, "lcm-logger file")->required()->check(CLI::ExistingFile);
  m.info->add_flag("--json", m.json, "print the figures as JSON");
  m.info->add_option("--session", m.session,
                     "bus session the recording was made in (32 hex digits); default: the <file>.session file beside it, else "
      "$TROCAR_BUS_SESSION, else none (the system key)");

  m.export_ = m.log->add_subcommand("export", "One CSV per channel (flattened fields, time_s column), or one MCAP "
                                               "file for Foxglove/PlotJuggler; streams");
  m.export_->add_option("file", m.file, "lcm-logger file")->required()->check(CLI::ExistingFile);
  m.export_->add_option("--out", m.out_dir, "csv: directory for the CSV files (created); mcap: the .mcap file")
      ->required();
  m.export_->add_option("--format", m.format, "csv (one file per channel) or mcap (JSON messages, zstd chunks)")
      ->check(CLI::IsMember({"csv", "mcap"}))
      ->capture_default_str();
  m.export_->add_flag("--quiet", m.quiet, "no progress and no per-channel lines");

  m.plot = m.log->add_subcommand("plot", "PNG and SVG figures with gnuplot, and index.html with summary.json");
  m.plot->add_option("file", m.plot_options.log, "lcm-logger file")->required()->check(CLI::ExistingFile);
  m.plot->add_option("--out", m.plot_options.out_dir, "directory for figures and index.html (created)")->required();
  m.plot->add_option("--arm", m.plot_options.arm,
                     "arm YAML for the joint limits (default: the recorded scenario's, else config/arms/lab_arm.yaml)")
      ->check(CLI::ExistingFile);
  m.plot->add_option("--summary", m.plot_options.summary, "summary.json to show (default: beside the log)")
      ->check(CLI::ExistingFile);
  m.plot->add_option("--gnuplot", m.plot_options.gnuplot, "gnuplot executable")->capture_default_str();

  m.reanalyze = m.log->add_subcommand("reanalyze", "Recompute clearance and RCM error from the recorded joint states "
                                                   "with another arm or ring; CSV and figures beside the recorded values");
  m.reanalyze->add_option("file", m.reanalyze_options.log, "lcm-logger file")->required()->check(CLI::ExistingFile);
  m.reanalyze->add_option("--arm", m.reanalyze_options.arm, "arm YAML with the link dimensions to use")
      ->required()
      ->check(CLI::ExistingFile);
  m.reanalyze->add_option("--ring", m.reanalyze_options.ring,
                          "cx,cy,cz,radius[,tube_radius[,ax,ay,az]] in m (axis = ring axis a_c); default: the "
                          "recorded TROCAR_INCISION");
  m.reanalyze->add_option("--out", m.reanalyze_options.out_dir, "directory for reanalysis.csv and figures")
      ->capture_default_str();
  m.reanalyze_options.out_dir = "reanalysis";
  m.reanalyze->add_option("--gnuplot", m.reanalyze_options.gnuplot, "gnuplot executable")->capture_default_str();
  add_check(m);

  m.hands_on = m.log->add_subcommand(
      "hands-on", "Hands-on figures from a recording: passivity towards the hand recomputed at every hands_on_t "
                  "sample, v_u tracking, lateral wall force, hand force, |x_c|; exit 0 passive, 1 a violation, 2 no "
                  "HANDS_ON in it");
  m.hands_on->add_option("file", m.file, "lcm-logger file")->required()->check(CLI::ExistingFile);
  m.hands_on->add_flag("--json", m.json, "print the figures as JSON");
}

void LogCommand::add_check(Impl& m) {
  m.check = m.log->add_subcommand(
      "check", "Verify the safety invariants from a recording alone (stops hold, clears before motion, limits, "
               "authorised writer, RCM bound); exit 0 pass, 1 violation (names the first event), 2 cannot check");
  m.check->add_option("file", m.file, "lcm-logger file")->required()->check(CLI::ExistingFile);
  m.check->add_option("--arm", m.arm, "arm YAML (default: arm_path of summary.json beside the recording)")
      ->check(CLI::ExistingFile);
  m.check->add_flag("--json", m.json, "print the report as JSON");
  m.check->add_option("--session", m.session,
                      "bus session the recording was made in (32 hex digits); default: the <file>.session file beside it, else "
      "$TROCAR_BUS_SESSION, else none (the system key)");
  log::CheckConfig& c = m.check_config;
  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  auto degrees = [&m](const char* name, double& value, const char* help) {
    m.check->add_option_function<double>(name, [&value](double v) { value = v * kDeg; }, help)
        ->default_str((std::ostringstream() << value / kDeg).str());
  };
  m.check->add_option("--stop-grace", c.stop_grace, "the arm may still move this long after a stop latches [s]")
      ->capture_default_str();
  degrees("--motion-tolerance-deg", c.motion_tolerance,
          "while latched (after the grace) no joint moves further than this [deg]");
  degrees("--command-tolerance-deg", c.command_tolerance,
          "a command applied while latched may differ from the held one by this much [deg]");
  m.check->add_option("--speed-tolerance", c.speed_tolerance, "speeds may exceed max_velocity by this fraction [-]")
      ->capture_default_str();
  m.check->add_option("--velocity-tolerance", c.velocity_tolerance,
                      "measured joint velocities may exceed max_velocity by this fraction [-]")
      ->capture_default_str();
  m.check->add_option("--step-jitter", c.step_jitter, "time added to the logger's dt in the step bound [s]")
      ->capture_default_str();
  degrees("--limit-tolerance-deg", c.limit_tolerance, "measured joints may be this far beyond a limit [deg]");
  m.check->add_option("--max-rcm-error", c.max_rcm_error, "in RCM, |x_c| above this ... (controller default) [m]")
      ->capture_default_str();
  m.check->add_option("--rcm-error-timeout", c.rcm_error_timeout, "... for this long needs a stop (controller default) [s]")
      ->capture_default_str();
  m.check->add_option("--rcm-stop-allowance", c.rcm_stop_allowance, "... which may reach the recording this late [s]")
      ->capture_default_str();
  m.check->add_option("--monitor-timeout", c.monitor_timeout,
                      "a monitor silent this long is a stop, 0 = not checked [s]")
      ->capture_default_str();
  m.check->add_option("--channel-prefix", c.channel_prefix, "prefix of the channel names (the services' one)");
  m.check->add_option("--max-violations", c.max_violations, "violations listed (all are counted)")->capture_default_str();
  m.check->add_flag("--allow-damage", c.allow_damage, "check what is readable of a recording damaged inside");
}

LogCommand::~LogCommand() = default;

bool LogCommand::parsed() const { return impl_->log->parsed(); }

namespace {

void print_damage(const std::vector<log::LogDamage>& damage, int64_t count, const std::string& file, std::ostream& err) {
  for (const log::LogDamage& d : damage) err << "trocar log: " << file << ": " << d.describe() << "\n";
  if (count > static_cast<int64_t>(damage.size())) {
    err << "trocar log: " << file << ": ... and " << count - static_cast<int64_t>(damage.size())
        << " more damaged regions\n";
  }
}

// What both export formats left out: events of unknown type, of channels beyond the table, damage.
template <typename Result>
void print_skipped(const Result& result, const std::string& file, std::ostream& out, std::ostream& err) {
  if (result.unknown_type_events) {
    out << result.unknown_type_events << " event(s) of unknown type not exported, channels:";
    for (const std::string& c : result.unknown_channels) out << " " << c;
    out << "\n";
  }
  if (result.overflow_events) {
    err << "trocar log: " << file << ": " << result.overflow_events << " event(s) on channels beyond the first "
        << log::kMaxExportChannels << " not exported\n";
  }
  print_damage(result.damage, result.damage_count, file, err);
}

// Both formats: `run(progress)` exports; then a line per channel (`describe` writes its start)
// unless quiet, the line `summary(result)` writes, what was skipped; the exit code (1: damage,
// undecodable messages or channels left out).
template <typename Run, typename Summary, typename Describe>
int export_and_report(bool quiet, const std::string& file, Run run, Summary summary, Describe describe,
                      std::ostream& out, std::ostream& err) {
  log::ProgressPrinter progress("export", err);
  const auto result = run(quiet ? log::ProgressFn{} : progress.callback());
  progress.finish();
  int64_t decode_errors = 0;
  for (const auto& c : result.channels) {
    decode_errors += c.decode_errors;
    if (quiet) continue;
    describe(c);
    if (c.decode_errors) out << ", " << c.decode_errors << " undecodable message(s) skipped";
    out << "\n";
  }
  summary(result);
  print_skipped(result, file, out, err);
  return result.damage_count > 0 || decode_errors > 0 || result.overflow_events > 0 ? 1 : 0;
}

}  // namespace

int LogCommand::run_export(Impl& m, std::ostream& out, std::ostream& err) {
  if (m.format == "mcap") {
    const auto run = [&m](log::ProgressFn progress) {
      return log::export_mcap(m.file, {.out_file = m.out_dir, .progress = std::move(progress)});
    };
    const auto summary = [&out](const log::McapExportResult& r) {
      out << "exported " << r.messages << " of " << r.events << " events on " << r.channels.size()
          << " channels into " << r.file << " (" << r.chunks << " zstd chunks, " << r.out_bytes << " bytes)\n";
    };
    const auto describe = [&out](const log::McapChannel& c) {
      out << c.channel << ": " << c.messages << " messages (" << log::type_name(c.type) << ")";
    };
    return export_and_report(m.quiet, m.file, run, summary, describe, out, err);
  }
  const auto run = [&m](log::ProgressFn progress) {
    return log::export_csv(m.file, {.out_dir = m.out_dir, .progress = std::move(progress)});
  };
  const auto summary = [&out, &m](const log::ExportResult& r) {
    out << "exported " << r.events << " events into " << r.channels.size() << " CSV files in " << m.out_dir
        << (r.passes == 2 ? " (2 passes: some arrays grew)" : "") << "\n";
  };
  const auto describe = [&out](const log::ExportedChannel& c) {
    out << c.file << ": " << c.rows << " rows, " << c.columns << " columns (" << log::type_name(c.type) << ")";
  };
  return export_and_report(m.quiet, m.file, run, summary, describe, out, err);
}

int LogCommand::run_check(Impl& m, std::ostream& out, std::ostream& err) {
  // Setup problems (no arm, no key, bad flags) throw trocar::Error: main prints them, exit 2.
  const log::ArmChoice arm = log::choose_arm(m.file, m.arm);
  const ArmModel model = load_arm_model(arm.path);
  const service::BusKey key = log::recording_key(m.file, m.session);  // the session it was made in
  log::ProgressPrinter progress("check", err);
  log::CheckReport report = log::check_log(m.file, model, key, m.check_config, progress.callback());
  progress.finish();
  report.arm_path = arm.path;
  report.arm_source = arm.source;
  if (m.json) {
    out << log::check_json(report);
  } else {
    log::print_check(report, out);
  }
  return log::check_exit_code(report);
}

int check_demo_recording(const std::string& log, const std::string& arm_path, std::string& summary_json,
                         std::ostream& out) {
  nlohmann::json entry;
  int code = 2;
  try {
    const ArmModel model = load_arm_model(arm_path);
    const service::BusKey key = log::recording_key(log, "");  // the demo's session, beside the recording
    log::CheckReport report = log::check_log(log, model, key, log::CheckConfig{});
    report.arm_path = arm_path;
    report.arm_source = "the demo's arm";
    code = log::check_exit_code(report);
    entry = nlohmann::json::parse(log::check_json(report, true));
    out << "log check: " << log::check_verdict(report) << " (" << report.events << " events, "
        << report.latch_count << " latch(es), " << report.violation_count << " violation(s))";
    if (const log::Violation* v = report.first()) out << "; first: " << v->describe();
    if (code == 2) out << "; " << log::cannot_check_reason(report);
    out << "\n";
  } catch (const std::exception& e) {
    entry = {{"verdict", "cannot_check"}, {"cannot_check", e.what()}};
    out << "log check: cannot_check: " << e.what() << "\n";
  }
  entry["exit_code"] = code;
  nlohmann::json summary = nlohmann::json::parse(summary_json, nullptr, false);
  if (summary.is_object()) {
    summary["log_check"] = entry;
    summary_json = summary.dump(2) + "\n";
  }
  return code;
}

namespace {

void print_hands_on(const log::HandsOnReport& r, std::ostream& out) {
  out << std::setprecision(4);
  out << "hands-on: " << r.samples << " samples in " << r.episodes << " episode(s), " << r.duration << " s, law "
      << (r.law.empty() ? "-" : r.law) << (r.seq_gaps ? ", " + std::to_string(r.seq_gaps) + " sample(s) not recorded" : "")
      << "\n";
  out << "  passivity: min margin " << r.min_margin * 1e3 << " mJ at t = " << r.min_margin_time << " s (energy in "
      << r.min_margin_energy * 1e3 << " mJ), " << r.violations << " violation(s); controller's own min "
      << r.controller_min_margin * 1e3 << " mJ\n";
  out << "  v_u: RMS target [" << r.rms_v_u[0] << ", " << r.rms_v_u[1] << ", " << r.rms_v_u[2] << ", " << r.rms_v_u[3]
      << "], RMS error [" << r.rms_v_u_error[0] << ", " << r.rms_v_u_error[1] << ", " << r.rms_v_u_error[2] << ", "
      << r.rms_v_u_error[3] << "] (m/s, rad/s), relative " << r.v_u_relative_error * 100 << " %, over 50 ms "
      << r.v_u_relative_error_50ms * 100 << " %\n";
  out << "  wall: max lateral force " << r.max_wall_force << " N (RMS " << r.rms_wall_force << " N), max deflection "
      << r.max_deflection * 1e3 << " mm; whole run " << r.max_wall_force_run << " N\n";
  out << "  hand: max axial " << r.max_hand_axial << " N, lateral " << r.max_hand_lateral << " N; sensor max "
      << r.max_wrench_force << " N\n";
  out << "  rcm: max |x_c| " << r.max_rcm_error * 1e3 << " mm, depth " << r.min_depth * 1e3 << " .. "
      << r.max_depth * 1e3 << " mm\n";
}

int hands_on_exit_code(const log::HandsOnReport& r) { return r.samples == 0 ? 2 : r.violations > 0 ? 1 : 0; }

}  // namespace

int add_hands_on_figures(const std::string& log, std::string& summary_json, std::ostream& out) {
  nlohmann::json summary = nlohmann::json::parse(summary_json, nullptr, false);
  try {
    const log::HandsOnReport r = log::analyze_hands_on(log);
    if (r.samples == 0) return 2;
    print_hands_on(r, out);
    if (summary.is_object()) {
      summary["hands_on"] = nlohmann::json::parse(r.json());
      summary_json = summary.dump(2) + "\n";
    }
    return hands_on_exit_code(r);
  } catch (const std::exception& e) {
    out << "hands-on: cannot read " << log << ": " << e.what() << "\n";
    return 2;
  }
}

int LogCommand::run(std::ostream& out, std::ostream& err) {
  Impl& m = *impl_;
  if (m.hands_on->parsed()) {
    const log::HandsOnReport r = log::analyze_hands_on(m.file);
    if (m.json) {
      out << nlohmann::json::parse(r.json()).dump(2) << "\n";
    } else if (r.samples == 0) {
      out << "hands-on: " << m.file << " has no TROCAR_HANDS_ON samples\n";
    } else {
      print_hands_on(r, out);
    }
    return hands_on_exit_code(r);
  }
  if (m.info->parsed()) {
    log::ProgressPrinter progress("info", err);
    // MACs are checked with the system key when there is one (--key-file sets TROCAR_KEY_FILE), as
    // the recording's session makes it (--session, <file>.session, $TROCAR_BUS_SESSION).
    const log::LogInfo info = log::analyze_log(m.file, progress.callback(), log::find_info_key("", m.file, m.session));
    progress.finish();
    if (m.json) {
      out << log::info_json(info);
    } else {
      log::print_info(info, out);
    }
    return info.damage_count > 0 || info.decode_errors > 0 ? 1 : 0;
  }
  if (m.export_->parsed()) return run_export(m, out, err);
  if (m.plot->parsed()) {
    const LogPlotResult result = plot_log(m.plot_options, out);
    return result.damage_count > 0 ? 1 : 0;
  }
  if (m.reanalyze->parsed()) return reanalyze_log(m.reanalyze_options, out);
  if (m.check->parsed()) return run_check(m, out, err);
  return 2;
}

}  // namespace trocar
