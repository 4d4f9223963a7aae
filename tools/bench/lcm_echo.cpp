// trocar-lcm-echo: the bare LCM round trip that trocar-latency-bench compares the controller with.
// Every joint_state_t on --state-channel is answered at once by a joint_command_t on
// --command-channel with source_seq = the state's seq and the state's positions: no validation, no
// control law, no rate loop; just decode, copy, encode, publish. Exits 0 on SIGINT/SIGTERM.

#include <CLI/CLI.hpp>
#include <lcm/lcm-cpp.hpp>

#include <csignal>
#include <cstdint>
#include <ctime>
#include <iostream>
#include <string>
#include <vector>

#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"

namespace {

volatile std::sig_atomic_t g_stop = 0;

void on_signal(int) { g_stop = 1; }

int64_t wall_utime() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

//! Decodes into one reused state, answers into one reused command and buffer: no allocation once
//! the first message has sized them.
class Echo {
 public:
  Echo(lcm::LCM& lcm, std::string command_channel) : lcm_(lcm), command_channel_(std::move(command_channel)) {}

  //! Raw LCM handler: decode, copy, publish.
  void on_state(const lcm::ReceiveBuffer* rbuf, const std::string& /*channel*/) {
    if (state_.decode(rbuf->data, 0, static_cast<int>(rbuf->data_size)) < 0) {
      ++undecodable_;
      return;
    }
    command_.utime = wall_utime();
    command_.seq = seq_++;
    command_.mode = trocar::joint_command_t::MODE_HOLD;
    command_.source_seq = state_.seq;
    command_.num_joints = state_.num_joints;
    command_.positions = state_.positions;  // same size every time: no allocation
    command_.velocities.assign(state_.positions.size(), 0.0);
    const int size = command_.getEncodedSize();
    if (buffer_.size() < static_cast<std::size_t>(size)) buffer_.resize(static_cast<std::size_t>(size));
    command_.encode(buffer_.data(), 0, size);
    lcm_.publish(command_channel_, buffer_.data(), static_cast<unsigned>(size));
  }

  //! Commands published [count].
  int64_t echoed() const { return seq_; }
  //! Datagrams that did not decode as joint_state_t [count].
  int64_t undecodable() const { return undecodable_; }

 private:
  lcm::LCM& lcm_;
  std::string command_channel_;
  trocar::joint_state_t state_{};
  trocar::joint_command_t command_{};
  std::vector<uint8_t> buffer_;
  int64_t seq_ = 0;
  int64_t undecodable_ = 0;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "trocar-lcm-echo: answers every joint_state_t with a joint_command_t (source_seq = seq) at once; the bare "
      "LCM round trip of trocar-latency-bench"};
  std::string url = "udpm://239.255.76.67:7667?ttl=0";
  std::string state_channel = "TROCAR_JOINT_STATE";
  std::string command_channel = "TROCAR_JOINT_COMMAND";
  app.add_option("--lcm-url", url, "LCM URL")->capture_default_str();
  app.add_option("--state-channel", state_channel, "joint_state_t input")->capture_default_str();
  app.add_option("--command-channel", command_channel, "joint_command_t output")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  lcm::LCM lcm(url);
  if (!lcm.good()) {
    std::cerr << "trocar-lcm-echo: cannot open LCM URL '" << url << "': expected a working udpm:// or memq:// URL\n";
    return 2;
  }
  struct sigaction action {};
  action.sa_handler = on_signal;  // no SA_RESTART: the poll in handleTimeout returns on a signal
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);

  Echo echo(lcm, command_channel);
  lcm.subscribe(state_channel, &Echo::on_state, &echo);
  while (g_stop == 0) {
    if (lcm.handleTimeout(100) < 0 && g_stop == 0) {  // < 0 also when a stop signal interrupts the wait
      std::cerr << "trocar-lcm-echo: LCM handle failed\n";
      return 1;
    }
  }
  std::cerr << "trocar-lcm-echo: " << echo.echoed() << " commands echoed, " << echo.undecodable()
            << " undecodable datagrams\n";
  return 0;
}
