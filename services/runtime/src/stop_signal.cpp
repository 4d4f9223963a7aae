#include "trocar/service/stop_signal.hpp"

#include <csignal>
#include <cstring>
#include <string>

#include "trocar/error.hpp"

namespace trocar::service {
namespace {

volatile std::sig_atomic_t g_stop = 0;
volatile std::sig_atomic_t g_signal = 0;

extern "C" void on_stop_signal(int signal_number) {
  g_signal = signal_number;
  g_stop = 1;
}

}  // namespace

void install_stop_handlers() {
  struct sigaction action {};
  action.sa_handler = &on_stop_signal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = 0;  // no SA_RESTART: ppoll/clock_nanosleep return EINTR
  // SIGHUP too: a closed terminal or ssh session must stop a service (and `trocar demo`, which then
  // stops its children) in order, not kill it and leave what it started running.
  for (int signal_number : {SIGINT, SIGTERM, SIGHUP}) {
    if (sigaction(signal_number, &action, nullptr) != 0) {
      throw Error("stop_signal: sigaction(" + std::to_string(signal_number) +
                  ") failed: " + std::strerror(errno));
    }
  }
  // A reader that went away (`trocar demo | head`) is an EPIPE on the next write, not a death.
  std::signal(SIGPIPE, SIG_IGN);
}

bool stop_requested() { return g_stop != 0; }

int stop_signal() { return static_cast<int>(g_signal); }

void request_stop() { g_stop = 1; }

void reset_stop() {
  g_stop = 0;
  g_signal = 0;
}

}  // namespace trocar::service
