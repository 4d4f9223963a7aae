#pragma once

// What every service's main() does after parsing its flags, written once: validate the common
// options, start logging, name the channels, install the stop handlers, then run `body` (load the
// files, validate the config, construct the node, run it) on the system clock. A trocar::Error
// anywhere becomes one line "<program>: <message>" on stderr and exit code 2.

#include <functional>

#include "trocar/service/clock.hpp"
#include "trocar/service/options.hpp"

namespace trocar::service {

//! Runs a service's setup and loop; returns body's exit code, or 2 after a trocar::Error.
int run_service(const char* program, const char* service, const ServiceOptions& options, ChannelFlags& channels,
                const std::function<int(const Clock&)>& body);

}  // namespace trocar::service
