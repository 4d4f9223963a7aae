// trocar-lcm-echo: the round trip that trocar-latency-bench compares the controller with. Every
// joint_state_t on --state-channel is answered at once by a joint_command_t on --command-channel
// with source_seq = the state's seq and the state's positions: no validation, no control law, no
// rate loop; just check, decode, copy, encode, sign, publish. By default it does what the bus
// requires of every trocar process and nothing else: the state's MAC and writer order are checked
// (service::ChannelAuth) and the command is signed (service::BusSigner) with the system key.
// --no-auth gives the bare LCM round trip of the protocol before authentication (no check, an
// unsigned command). Exits 0 on SIGINT/SIGTERM.

#include <CLI/CLI.hpp>
#include <lcm/lcm-cpp.hpp>

#include <csignal>
#include <cstdint>
#include <ctime>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "trocar/error.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/service/bus_auth.hpp"

namespace {

volatile std::sig_atomic_t g_stop = 0;

void on_signal(int) { g_stop = 1; }

int64_t wall_utime() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

int64_t monotonic_us() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

//! Decodes into one reused state, answers into one reused command and buffer: no allocation once
//! the first message has sized them. With a key, checks each state and signs each command.
class Echo {
 public:
  Echo(lcm::LCM& lcm, std::string command_channel, const std::optional<trocar::service::BusKey>& key)
      : lcm_(lcm), command_channel_(std::move(command_channel)), key_(key) {
    if (key_) signer_.emplace(*key_);
  }

  //! Raw LCM handler: check, decode, copy, sign, publish.
  void on_state(const lcm::ReceiveBuffer* rbuf, const std::string& channel) {
    const auto* data = static_cast<const uint8_t*>(rbuf->data);
    if (key_ && !auth_.check(*key_, channel, data, rbuf->data_size, monotonic_us()).verdict.ok()) {
      ++rejected_;
      return;
    }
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
    if (signer_) signer_->sign(command_channel_, buffer_.data(), static_cast<std::size_t>(size));
    lcm_.publish(command_channel_, buffer_.data(), static_cast<unsigned>(size));
  }

  //! Commands published [count].
  int64_t echoed() const { return seq_; }
  //! Datagrams that did not decode as joint_state_t [count].
  int64_t undecodable() const { return undecodable_; }
  //! States whose MAC or writer order the check refused [count].
  int64_t rejected() const { return rejected_; }

 private:
  lcm::LCM& lcm_;
  std::string command_channel_;
  std::optional<trocar::service::BusKey> key_;
  std::optional<trocar::service::BusSigner> signer_;
  trocar::service::ChannelAuth auth_;
  trocar::joint_state_t state_{};
  trocar::joint_command_t command_{};
  std::vector<uint8_t> buffer_;
  int64_t seq_ = 0;
  int64_t undecodable_ = 0;
  int64_t rejected_ = 0;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "trocar-lcm-echo: answers every joint_state_t with a joint_command_t (source_seq = seq) at once, checking "
      "each state's MAC and signing each command; the reference round trip of trocar-latency-bench"};
  std::string url = "udpm://239.255.76.67:7667?ttl=0";
  std::string state_channel = "TROCAR_JOINT_STATE";
  std::string command_channel = "TROCAR_JOINT_COMMAND";
  std::string key_file;
  bool no_auth = false;
  app.add_option("--lcm-url", url, "LCM URL")->capture_default_str();
  app.add_option("--state-channel", state_channel, "joint_state_t input")->capture_default_str();
  app.add_option("--command-channel", command_channel, "joint_command_t output")->capture_default_str();
  app.add_option("--key-file", key_file, "system bus key (default: $TROCAR_KEY_FILE, else ~/.config/trocar/bus.key)");
  app.add_flag("--no-auth", no_auth, "bare LCM: no MAC check, unsigned commands (the protocol before authentication)");
  CLI11_PARSE(app, argc, argv);

  std::optional<trocar::service::BusKey> key;
  if (!no_auth) {
    try {
      key = trocar::service::BusKey::load(trocar::service::resolve_key_path(key_file));
    } catch (const trocar::Error& e) {
      std::cerr << "trocar-lcm-echo: " << e.what() << "\n";
      return 2;
    }
  }

  lcm::LCM lcm(url);
  if (!lcm.good()) {
    std::cerr << "trocar-lcm-echo: cannot open LCM URL '" << url << "': expected a working udpm:// or memq:// URL\n";
    return 2;
  }
  struct sigaction action {};
  action.sa_handler = on_signal;  // no SA_RESTART: the poll in handleTimeout returns on a signal
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);

  Echo echo(lcm, command_channel, key);
  lcm.subscribe(state_channel, &Echo::on_state, &echo);
  while (g_stop == 0) {
    if (lcm.handleTimeout(100) < 0 && g_stop == 0) {  // < 0 also when a stop signal interrupts the wait
      std::cerr << "trocar-lcm-echo: LCM handle failed\n";
      return 1;
    }
  }
  std::cerr << "trocar-lcm-echo: " << echo.echoed() << " commands echoed, " << echo.undecodable()
            << " undecodable datagrams, " << echo.rejected() << " states refused by the MAC or order check"
            << (key ? "" : " (--no-auth: nothing checked)") << "\n";
  return 0;
}
