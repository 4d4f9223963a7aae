#include "view_command.hpp"

#include <optional>

#include "trocar/launch/launcher.hpp"
#include "trocar/launch/supervisor.hpp"
#include "trocar/view/replay.hpp"
#include "trocar/view/view_server.hpp"

namespace trocar {

struct ViewCommand::Impl {
  CLI::App* view = nullptr;
  CLI::App* log_view = nullptr;
  view::ViewServerOptions live;
  std::string run_dir = "build/run";
  view::ReplayOptions replay;
};

ViewCommand::ViewCommand(CLI::App& app) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.view = app.add_subcommand("view",
                              "Live 3-D view in the browser: the arm, tool, ring, clearance, |x_c|, tip trace, "
                              "banner and plots on http://127.0.0.1:PORT/ (read-only; docs/view.md)");
  m.view->add_option("--port", m.live.port, "TCP port on 127.0.0.1, 0 = any free one")->capture_default_str();
  m.view->add_option(
      "--lcm-url", m.live.lcm_url,
      "LCM URL; default: the run dir's bus, else $LCM_DEFAULT_URL, else udpm://239.255.76.67:7667?ttl=0");
  m.view->add_option("--channel-prefix", m.live.channel_prefix, "prefix of every channel name (letters, digits, '_')");
  m.view->add_option("--run-dir", m.run_dir, "run dir of `trocar up`: its bus and session unless --lcm-url")
      ->capture_default_str();
  m.view->add_option("--rate", m.live.update_rate, "most updates a second sent to each page [Hz]")
      ->capture_default_str();
  m.view->add_option("--max-clients", m.live.max_clients, "pages served at once")->capture_default_str();

  CLI::App* log = app.get_subcommand("log");
  m.log_view = log->add_subcommand("view",
                                   "One self-contained HTML file (works offline) that replays a recording: the live "
                                   "view's scene and plots with a timeline (play, pause, speed, scrub, step marks)");
  m.log_view->add_option("recording", m.replay.recording, "lcm-logger file")->required()->check(CLI::ExistingFile);
  m.log_view->add_option("-o,--output", m.replay.output, "HTML file to write")->required();
  m.log_view->add_option("--channel-prefix", m.replay.channel_prefix, "prefix of the channel names recorded");
  m.log_view->add_option("--frame-rate", m.replay.frame_rate, "frames kept per second of recording [Hz]")
      ->capture_default_str();
}

ViewCommand::~ViewCommand() = default;

bool ViewCommand::parsed() const { return impl_->view->parsed() || impl_->log_view->parsed(); }

int ViewCommand::run(std::ostream& out) {
  Impl& m = *impl_;
  if (m.log_view->parsed()) {
    const view::ReplayReport r = view::write_replay(m.replay);
    out << "trocar log view: " << m.replay.output << ": " << r.frames << " frames of " << r.duration << " s, "
        << r.steps << " step marks, " << r.bytes / 1024 << " KiB (from " << r.events << " messages)\n";
    return 0;
  }
  // The bus of the run dir's system, unless the flags name another (as `trocar status`).
  view::ViewServerOptions options = m.live;
  const std::optional<launch::RunBus> bus = launch::Supervisor::read_run_bus(m.run_dir);
  if (options.lcm_url.empty() && bus) options.lcm_url = bus->lcm_url;
  if (options.channel_prefix.empty() && bus) options.channel_prefix = bus->channel_prefix;
  return view::run_view(options, launch::run_bus_key("", options.lcm_url, m.run_dir), out);
}

}  // namespace trocar
