#include "log_command.hpp"

#include <CLI/CLI.hpp>

#include <iostream>
#include <ostream>

#include "log_plot.hpp"
#include "trocar/error.hpp"
#include "trocar/log_export.hpp"
#include "trocar/log_info.hpp"

namespace trocar {

struct LogCommand::Impl {
  CLI::App* log = nullptr;
  CLI::App* info = nullptr;
  CLI::App* export_ = nullptr;
  CLI::App* plot = nullptr;
  CLI::App* reanalyze = nullptr;
  std::string file;
  bool json = false;
  bool quiet = false;
  std::string out_dir;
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

  m.export_ = m.log->add_subcommand("export", "One CSV per channel, flattened fields, time_s column; streams");
  m.export_->add_option("file", m.file, "lcm-logger file")->required()->check(CLI::ExistingFile);
  m.export_->add_option("--out", m.out_dir, "directory for the CSV files (created)")->required();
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

}  // namespace

int LogCommand::run(std::ostream& out, std::ostream& err) {
  Impl& m = *impl_;
  if (m.info->parsed()) {
    log::ProgressPrinter progress("info", err);
    const log::LogInfo info = log::analyze_log(m.file, progress.callback());
    progress.finish();
    if (m.json) {
      out << log::info_json(info);
    } else {
      log::print_info(info, out);
    }
    return info.damage_count > 0 || info.decode_errors > 0 ? 1 : 0;
  }
  if (m.export_->parsed()) {
    log::ProgressPrinter progress("export", err);
    log::ExportOptions options;
    options.out_dir = m.out_dir;
    if (!m.quiet) options.progress = progress.callback();
    const log::ExportResult result = log::export_csv(m.file, options);
    progress.finish();
    int64_t decode_errors = 0;
    for (const log::ExportedChannel& c : result.channels) {
      decode_errors += c.decode_errors;
      if (!m.quiet) {
        out << c.file << ": " << c.rows << " rows, " << c.columns << " columns (" << log::type_name(c.type) << ")";
        if (c.decode_errors) out << ", " << c.decode_errors << " undecodable message(s) skipped";
        out << "\n";
      }
    }
    out << "exported " << result.events << " events into " << result.channels.size() << " CSV files in " << m.out_dir
        << (result.passes == 2 ? " (2 passes: some arrays grew)" : "") << "\n";
    if (result.unknown_type_events) {
      out << result.unknown_type_events << " event(s) of unknown type not exported, channels:";
      for (const std::string& c : result.unknown_channels) out << " " << c;
      out << "\n";
    }
    if (result.overflow_events) {
      err << "trocar log: " << m.file << ": " << result.overflow_events << " event(s) on channels beyond the first "
          << log::kMaxExportChannels << " not exported\n";
    }
    print_damage(result.damage, result.damage_count, m.file, err);
    return result.damage_count > 0 || decode_errors > 0 || result.overflow_events > 0 ? 1 : 0;
  }
  if (m.plot->parsed()) {
    const LogPlotResult result = plot_log(m.plot_options, out);
    return result.damage_count > 0 ? 1 : 0;
  }
  if (m.reanalyze->parsed()) return reanalyze_log(m.reanalyze_options, out);
  return 2;
}

}  // namespace trocar
