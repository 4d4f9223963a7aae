#pragma once

// trocar-firmware-sim (the firmware ELF in simavr) as the integration tests of the host side run
// it: its pseudo-terminal behind a fixed link path, its JSON lines (stdout and stderr) read back
// from its log file. Header-only: the tests that use it link nlohmann_json already.

#include <signal.h>
#include <unistd.h>

#include <cstddef>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "process.hpp"

namespace trocar::integration {

class FirmwareHarness {
 public:
  //! Starts `exe` on `elf` with its pty linked at `link` (a stale link is removed first) and a
  //! pulse report every `report_period` [s]; waits up to 20 s for its "ready" line.
  //! @throw std::runtime_error when it does not start.
  FirmwareHarness(const std::string& exe, const std::string& elf, std::string link, double report_period,
                  std::string log_path)
      : link_(std::move(link)), log_(std::move(log_path)) {
    std::filesystem::remove(link_);
    process_ = std::make_unique<ChildProcess>(
        exe, std::vector<std::string>{elf, "--pty-link", link_, "--report-period", std::to_string(report_period)},
        log_);
    const double t0 = monotonic_s();
    while (monotonic_s() - t0 < 20.0) {
      poll_lines();
      if (ready_) return;
      usleep(10'000);
    }
    throw std::runtime_error("trocar-firmware-sim did not start: " + process_->log());
  }
  ~FirmwareHarness() { stop(); }
  FirmwareHarness(const FirmwareHarness&) = delete;
  FirmwareHarness& operator=(const FirmwareHarness&) = delete;

  //! Ends the simulator: the pty's master side closes and the link path goes.
  void stop() {
    if (process_) process_->stop(SIGTERM, 5.0);
    process_.reset();
  }
  const std::string& link() const { return link_; }

  //! Parses the lines appended since the last call; returns the new "pulses" reports.
  std::vector<nlohmann::json> poll_lines() {
    std::vector<nlohmann::json> out;
    std::ifstream in(log_);
    in.seekg(static_cast<std::streamoff>(offset_));
    std::string line;
    while (std::getline(in, line)) {
      if (in.eof()) break;  // partial last line: read it next time
      offset_ += line.size() + 1;
      auto j = nlohmann::json::parse(line, nullptr, false);
      if (j.is_discarded() || !j.is_object() || !j.contains("event")) continue;
      if (j["event"] == "ready") ready_ = true;
      if (j["event"] == "pulses") {
        reports_.push_back(j);
        out.push_back(j);
      }
    }
    return out;
  }
  //! Every "pulses" report read so far.
  const std::vector<nlohmann::json>& reports() const { return reports_; }

 private:
  std::string link_;
  std::string log_;
  std::unique_ptr<ChildProcess> process_;
  std::size_t offset_ = 0;
  bool ready_ = false;
  std::vector<nlohmann::json> reports_;
};

}  // namespace trocar::integration
