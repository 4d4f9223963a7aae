#include "auth_cost.hpp"

#include <cmath>
#include <cstdint>
#include <iomanip>
#include <sstream>
#include <vector>

#include "bench_util.hpp"
#include "trocar/joint_command_t.hpp"
#include "trocar/joint_state_t.hpp"
#include "trocar/plan_t.hpp"
#include "trocar/safety_t.hpp"
#include "trocar/service/channels.hpp"

namespace trocar::bench {
namespace {

using nlohmann::json;

//! How many calls each figure of one type is the median over.
struct Counts {
  std::size_t batch;
  std::size_t samples;
};

template <typename T>
json measure_type(const service::BusKey& key, const char* channel, const T& msg, Counts counts) {
  const int size = msg.getEncodedSize();
  std::vector<uint8_t> buffer(static_cast<std::size_t>(size));
  const auto bytes = static_cast<std::size_t>(size);
  json out = {{"channel", channel}, {"bytes", size}, {"batch", counts.batch}, {"samples", counts.samples}};

  // Reference 1: what every publish costs already (LcmNode::publish sizes and encodes each time).
  const std::vector<double> encode = time_per_call(1, counts.batch, counts.samples, [&](std::size_t) {
    const int n = msg.getEncodedSize();
    keep(msg.encode(buffer.data(), 0, n));
  });
  service::BusSigner signer(key);
  const std::vector<double> sign = time_per_call(
      1, counts.batch, counts.samples, [&](std::size_t) { keep(signer.sign(channel, buffer.data(), bytes)); });
  // The signed bytes must be what a receiver accepts, and still decode as the message.
  T decoded{};
  if (!service::mac_valid(key, channel, buffer.data(), bytes) || decoded.decode(buffer.data(), 0, size) != size ||
      decoded.auth.writer != signer.writer() || decoded.auth.counter != signer.counter(channel)) {
    out["ok"] = false;
    out["error"] = std::string(T::getTypeName()) + ": the signed encoding does not verify or decode";
    return out;
  }
  // Reference 2: what every receive costs already (decode into a reused message).
  const std::vector<double> decode = time_per_call(1, counts.batch, counts.samples,
                                                   [&](std::size_t) { keep(decoded.decode(buffer.data(), 0, size)); });

  // check() accepts a counter only once per writer: a batch of copies signed in order (counters
  // 1..batch) goes through a fresh ChannelAuth in every sample, so every call takes the accepting
  // path of a live writer (MAC, retired list, order), as in a service.
  std::vector<std::vector<uint8_t>> copies(counts.batch, buffer);
  service::BusSigner batch_signer(key);
  for (auto& copy : copies) batch_signer.sign(channel, copy.data(), bytes);
  std::vector<double> check;
  check.reserve(counts.samples);
  std::size_t refused = 0;
  constexpr int64_t kNow = 1'000'000;                  // receive time [us]: one writer, live throughout
  for (std::size_t s = 0; s <= counts.samples; ++s) {  // sample 0 warms up
    service::ChannelAuth auth(service::WriterPolicy::kSingle);
    const auto start = Clock::now();
    for (const auto& copy : copies) refused += auth.check(key, channel, copy.data(), bytes, kNow).verdict.ok() ? 0 : 1;
    const auto stop = Clock::now();
    if (s > 0) check.push_back(elapsed_ns(start, stop) / static_cast<double>(counts.batch));
  }
  if (refused != 0) {
    out["ok"] = false;
    out["error"] = std::string(T::getTypeName()) + ": " + std::to_string(refused) + " signed messages refused";
    return out;
  }
  const Stats e = summarize(encode);
  const Stats g = summarize(sign);
  const Stats d = summarize(decode);
  const Stats c = summarize(check);
  out["ok"] = true;
  out["encode_ns"] = to_json(e);
  out["sign_ns"] = to_json(g);
  out["decode_ns"] = to_json(d);
  out["check_ns"] = to_json(c);
  out["sign_over_encode"] = g.median / e.median;
  out["check_over_decode"] = c.median / d.median;
  out["sign_ns_per_byte"] = g.median / static_cast<double>(size);
  return out;
}

}  // namespace

json measure_auth_cost(const service::BusKey& key, int joints, bool quick) {
  const Counts small = quick ? Counts{100, 50} : Counts{100, 2000};
  const Counts large = quick ? Counts{10, 10} : Counts{10, 500};
  joint_state_t state{};
  state.utime = 1'765'000'000'000'000;
  state.command_seq = 41;
  state.command_writer = 0x0123456789abcdef;
  state.num_joints = joints;
  joint_command_t command{};
  command.utime = state.utime;
  command.mode = joint_command_t::MODE_RCM;
  command.num_joints = joints;
  for (int j = 0; j < joints; ++j) {
    state.names.push_back("j" + std::to_string(j + 1));
    state.positions.push_back(0.1 * j);
    state.velocities.push_back(0.01 * j);
    command.positions.push_back(0.1 * j);
    command.velocities.push_back(0.01 * j);
  }
  safety_t safety{};
  safety.utime = state.utime;
  safety.state = safety_t::STATE_STOP;
  safety.latched = true;
  safety.cause = safety_t::CAUSE_CLEARANCE;
  safety.reason = "link 4 clearance 0.0012 m < 0.002 m";
  safety.source = "distance_monitor";
  safety.clear_seq = -1;
  safety.latch_id = 1;
  plan_t plan{};
  plan.utime = state.utime;
  plan.name = "approach";
  plan.num_points = plan_t::MAX_POINTS;
  plan.num_joints = joints;
  plan.num_values = plan.num_points * joints;
  for (int k = 0; k < plan.num_points; ++k) plan.time_from_start.push_back(0.02 * k);
  plan.positions.assign(static_cast<std::size_t>(plan.num_values), 0.5);
  plan.velocities.assign(static_cast<std::size_t>(plan.num_values), 0.05);

  json types = json::object();
  bool ok = true;
  std::string error;
  auto add = [&](const char* name, json figures) {
    if (!figures.value("ok", false)) {
      ok = false;
      if (error.empty()) error = figures.value("error", std::string(name) + " failed");
    }
    types[name] = std::move(figures);
  };
  add("joint_state_t", measure_type(key, channel::kJointState, state, small));
  add("joint_command_t", measure_type(key, channel::kJointCommand, command, small));
  add("safety_t", measure_type(key, channel::kSafety, safety, small));
  add("plan_t", measure_type(key, channel::kPlan, plan, large));
  json out = {{"ok", ok},
              {"joints", joints},
              {"clock_overhead_ns", clock_overhead_ns()},
              {"protocol",
               "median over samples of batches of calls on one message: encode = getEncodedSize + encode into a "
               "reused buffer; sign = BusSigner::sign in place; decode = decode into a reused message; check = "
               "ChannelAuth::check (kSingle, one live writer) of copies signed with counters 1..batch"},
              {"types", types}};
  if (!ok) out["error"] = error;
  return out;
}

const char* const kAuthCostTypes[] = {"joint_state_t", "joint_command_t", "safety_t", "plan_t"};

std::string auth_cost_table(const json& cost) {
  const auto& kTypes = kAuthCostTypes;
  std::ostringstream out;
  out << "  type               bytes  encode ns  sign ns  decode ns  check ns  sign/encode  check/decode\n";
  for (const char* name : kTypes) {
    if (!cost["types"].contains(name)) continue;
    const json& t = cost["types"][name];
    if (!t.value("ok", false)) {
      out << "  " << std::left << std::setw(17) << name << "FAILED: " << t.value("error", std::string()) << "\n";
      continue;
    }
    out << "  " << std::left << std::setw(17) << name << std::right << std::setw(7) << t["bytes"].get<int>()
        << std::setw(11) << fmt(t["encode_ns"]["median"].get<double>()) << std::setw(9)
        << fmt(t["sign_ns"]["median"].get<double>()) << std::setw(11) << fmt(t["decode_ns"]["median"].get<double>())
        << std::setw(10) << fmt(t["check_ns"]["median"].get<double>()) << std::setw(13)
        << fmt(t["sign_over_encode"].get<double>(), 2) << std::setw(14) << fmt(t["check_over_decode"].get<double>(), 2)
        << "\n";
  }
  return out.str();
}

}  // namespace trocar::bench
