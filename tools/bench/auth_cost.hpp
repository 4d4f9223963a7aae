#pragma once

// The cost of authenticating one message on the bus (issue 10), per message type at the sizes the
// system sends: the sender's BusSigner::sign (writer, counter and keyed BLAKE2b-256 MAC written
// into the encoding's last 48 bytes) and the receiver's ChannelAuth::check (MAC, then the writer's
// order), each against the LCM work every message costs already: encode (getEncodedSize +
// encode) before signing, decode after checking. Part of trocar-latency-bench, so these figures
// and the end-to-end latency with authentication come from the same run.

#include <string>

#include <nlohmann/json.hpp>

#include "trocar/service/bus_auth.hpp"

namespace trocar::bench {

//! Times encode, sign, decode and check of joint_state_t and joint_command_t (`joints` joints),
//! safety_t (a typical stop) and plan_t (plan_t::MAX_POINTS points of `joints` joints, the largest
//! plan the planner sends). Each figure is the median of batches (Stats in ns per message); every
//! signed message is verified and every check must accept, else the result has "ok": false and an
//! "error". Small counts with `quick`.
nlohmann::json measure_auth_cost(const service::BusKey& key, int joints, bool quick);

//! The message types measure_auth_cost() measures, in the order they are printed.
extern const char* const kAuthCostTypes[4];

//! The table rows trocar-latency-bench prints for measure_auth_cost()'s result.
std::string auth_cost_table(const nlohmann::json& cost);

}  // namespace trocar::bench
