#include "trocar/service/service_main.hpp"

#include <iostream>

#include "trocar/error.hpp"
#include "trocar/service/logging.hpp"
#include "trocar/service/stop_signal.hpp"

namespace trocar::service {

int run_service(const char* program, const char* service, const ServiceOptions& options, ChannelFlags& channels,
                const std::function<int(const Clock&)>& body) {
  try {
    options.validate();
    init_logging(service, options.log_level);
    channels.apply(options);
    install_stop_handlers();
    const SystemClock clock;
    return body(clock);
  } catch (const Error& e) {
    std::cerr << program << ": " << e.what() << '\n';
    return 2;
  }
}

}  // namespace trocar::service
