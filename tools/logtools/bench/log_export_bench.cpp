// Export throughput of `trocar log export` against reading the same file raw (docs/benchmarks.md).
//
//   trocar_log_bench SOURCE.lcm [--minutes M | --events N] [--work DIR] [--runs N]
//
// Makes a log of at least M minutes (default 10) with SOURCE's channel mix and rates by repeating
// SOURCE's events with their log times shifted by SOURCE's duration (message contents, utime and
// seq inside the messages are copied unchanged), then, N times (default 3), times `cat LOG >
// /dev/null`, a plain read(2) of LOG in 1 MiB blocks with a checksum of its 64-bit words, and
// export_csv(LOG), in the same run, and prints each run and the median and spread of the runs.
// Figures, no assertions.

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "trocar/log_export.hpp"
#include "trocar/log_reader.hpp"

namespace fs = std::filesystem;

namespace {

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Reads `path` with read(2) in 1 MiB blocks and sums its 64-bit words: the least a pass over the
// file that looks at every byte does.
uint64_t read_and_checksum(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return 0;
  std::vector<uint64_t> block(1u << 17);
  uint64_t sum = 0;
  ssize_t got = 0;
  while ((got = ::read(fd, block.data(), block.size() * sizeof(uint64_t))) > 0) {
    const auto words = static_cast<std::size_t>(got) / sizeof(uint64_t);
    for (std::size_t i = 0; i < words; ++i) sum += block[i];
  }
  ::close(fd);
  return sum;
}

uint64_t directory_bytes(const fs::path& dir) {
  uint64_t bytes = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.is_regular_file()) bytes += entry.file_size();
  }
  return bytes;
}

// "median (min..max)" of `v`.
std::string median_spread(std::vector<double> v, int precision) {
  std::sort(v.begin(), v.end());
  char text[96];
  std::snprintf(text, sizeof text, "%.*f (%.*f..%.*f)", precision, v[v.size() / 2], precision, v.front(), precision,
                v.back());
  return text;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::cerr << "usage: trocar_log_bench SOURCE.lcm [--minutes M] [--work DIR] [--runs N]\n";
    return 2;
  }
  const std::string source = argv[1];
  double minutes = 10.0;
  std::string work = "build-log/bench";
  int runs = 3;
  double target_events = 0.0;  // > 0: at least this many events instead of --minutes
  for (int i = 2; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--minutes") minutes = std::stod(argv[i + 1]);
    else if (flag == "--work") work = argv[i + 1];
    else if (flag == "--runs") runs = std::stoi(argv[i + 1]);
    else if (flag == "--events") target_events = std::stod(argv[i + 1]);
    else {
      std::cerr << "trocar_log_bench: unknown flag " << flag << "\n";
      return 2;
    }
  }
  fs::create_directories(work);
  const std::string big = (fs::path(work) / "bench.lcm").string();

  // The source once, into memory (it is small: one demo run).
  std::vector<std::string> channels;
  std::vector<std::vector<uint8_t>> payloads;
  std::vector<int64_t> utimes;
  {
    trocar::log::LogReader reader(source);
    trocar::log::LogEvent ev;
    while (reader.next(ev)) {
      channels.emplace_back(ev.channel);
      payloads.emplace_back(ev.data, ev.data + ev.size);
      utimes.push_back(ev.utime);
    }
  }
  if (utimes.size() < 2) {
    std::cerr << "trocar_log_bench: " << source << " has fewer than 2 events\n";
    return 2;
  }
  const int64_t span = utimes.back() - utimes.front() + 10'000;
  const int copies = target_events > 0.0
                         ? static_cast<int>(std::ceil(target_events / static_cast<double>(utimes.size())))
                         : static_cast<int>(std::ceil(minutes * 60e6 / static_cast<double>(span)));
  {
    std::ofstream out(big, std::ios::binary);
    std::vector<uint8_t> buffer;
    int64_t n = 0;
    for (int c = 0; c < copies; ++c) {
      buffer.clear();
      for (std::size_t i = 0; i < utimes.size(); ++i) {
        trocar::log::append_event(buffer, n++, utimes[i] + c * span, channels[i], payloads[i].data(),
                                  static_cast<uint32_t>(payloads[i].size()));
      }
      out.write(reinterpret_cast<const char*>(buffer.data()), static_cast<std::streamsize>(buffer.size()));
    }
  }
  const double mb = static_cast<double>(fs::file_size(big)) / 1e6;
  const double events = static_cast<double>(utimes.size()) * copies;
  std::cout << "log: " << big << ": " << copies << " copies of " << source << " (" << utimes.size() << " events, "
            << 1e-6 * static_cast<double>(span) << " s) = " << events << " events, " << mb << " MB, "
            << copies * 1e-6 * static_cast<double>(span) / 60.0 << " min\n";

  const std::string cat = "cat '" + big + "' > /dev/null";
  std::vector<double> cat_mbs, sum_mbs, export_mbs, export_out_mbs, export_events, of_cat, of_sum;
  for (int r = 0; r < runs; ++r) {
    double t = now_s();
    if (std::system(cat.c_str()) != 0) return 1;
    const double raw = now_s() - t;
    t = now_s();
    const uint64_t checksum = read_and_checksum(big);
    const double summed = now_s() - t;
    t = now_s();
    trocar::log::ExportOptions options;
    options.out_dir = (fs::path(work) / "csv").string();
    const trocar::log::ExportResult result = trocar::log::export_csv(big, options);
    const double exp = now_s() - t;
    const double out_mb = static_cast<double>(directory_bytes(options.out_dir)) / 1e6;
    cat_mbs.push_back(mb / raw);
    sum_mbs.push_back(mb / summed);
    export_mbs.push_back(mb / exp);
    export_out_mbs.push_back(out_mb / exp);
    export_events.push_back(static_cast<double>(result.events) / exp);
    of_cat.push_back(100.0 * raw / exp);
    of_sum.push_back(100.0 * summed / exp);
    std::cout << "run " << r + 1 << ": raw read (cat) " << raw << " s = " << mb / raw << " MB/s; read+checksum "
              << summed << " s = " << mb / summed << " MB/s (sum " << (checksum & 0xFFFF) << "); export " << exp
              << " s = " << static_cast<double>(result.events) / exp << " events/s, " << mb / exp << " MB/s in, "
              << out_mb / exp << " MB/s out (" << out_mb << " MB CSV, " << result.passes << " pass(es)) = "
              << 100.0 * raw / exp << " % of cat, " << 100.0 * summed / exp << " % of read+checksum\n";
  }
  std::cout << "median (min..max) of " << runs << " runs: cat " << median_spread(cat_mbs, 0) << " MB/s; read+checksum "
            << median_spread(sum_mbs, 0) << " MB/s; export " << median_spread(export_mbs, 1) << " MB/s in, "
            << median_spread(export_out_mbs, 1) << " MB/s out, " << median_spread(export_events, 0)
            << " events/s; export / cat " << median_spread(of_cat, 2) << " %, export / read+checksum "
            << median_spread(of_sum, 2) << " %\n";
  return 0;
}
