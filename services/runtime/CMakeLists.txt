# trocar::service_core — what the pure service cores share, without LCM: clocks, input
# validation, the stop latch, heartbeat liveness, the incision guard and the channel names. A
# core's unit test links this and no liblcm (the generated types are header-only).
add_library(trocar_service_core
  src/arm_announcement.cpp
  src/bus_auth.cpp
  src/clock.cpp
  src/incision_guard.cpp
  src/peer_watch.cpp
  src/safety_latch.cpp
  src/session_key.cpp
  src/validation.cpp)
add_library(trocar::service_core ALIAS trocar_service_core)
target_include_directories(trocar_service_core PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_features(trocar_service_core PUBLIC cxx_std_20)
# libsodium signs and checks every message (bus_auth.hpp); its header stays in the .cpp.
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)
target_link_libraries(trocar_service_core PUBLIC trocar::lcmtypes_headers trocar::model Eigen3::Eigen
                      PRIVATE PkgConfig::SODIUM)
trocar_set_warnings(trocar_service_core)

# trocar::service — the LCM side every service node needs: LCM node with safe typed
# subscriptions, heartbeat, stop signals, fixed-rate loop, logging and the common flags.
add_library(trocar_service
  src/decode_guard.cpp
  src/heartbeat.cpp
  src/lcm_node.cpp
  src/logging.cpp
  src/options.cpp
  src/rate_loop.cpp
  src/service_main.cpp
  src/stop_signal.cpp)
add_library(trocar::service ALIAS trocar_service)
target_compile_features(trocar_service PUBLIC cxx_std_20)
# Public headers include the generated message types (and with them lcm-cpp.hpp) and the arm
# model; CLI11 and spdlog stay behind the .cpp files (options.hpp forward-declares CLI::App).
target_link_libraries(trocar_service
  PUBLIC trocar::service_core trocar::lcmtypes trocar::model
  PRIVATE CLI11::CLI11 spdlog::spdlog)
trocar_set_warnings(trocar_service)
