# trocar-bridge: LCM joint commands -> calibrated, ramped pulses -> the trocar firmware over serial.
#   trocar::bridge_core  every decision (BridgeCore: arming and the stop latch, calibration mapping,
#                        per-joint ramp, link state) and the calibration; no LCM, no logging, no clock,
#                        so tests/unit/bridge_core_test.cpp drives it without liblcm.
#   trocar::bridge       the node (Bridge: LcmNode + Transport around the core) and the transports;
#                        `trocar calibrate` reuses the calibration and the transports.
find_package(spdlog REQUIRED)
pkg_check_modules(LIBSERIALPORT REQUIRED IMPORTED_TARGET libserialport)

add_library(trocar_bridge_core STATIC calibration.cpp bridge_config.cpp bridge_link.cpp bridge_core.cpp)
add_library(trocar::bridge_core ALIAS trocar_bridge_core)
target_include_directories(trocar_bridge_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_bridge_core PUBLIC cxx_std_20)
target_link_libraries(trocar_bridge_core PUBLIC trocar::bridge_protocol trocar::service_core trocar::model
                      PRIVATE yaml-cpp)
trocar_set_warnings(trocar_bridge_core)

add_library(trocar_bridge_lib STATIC transport.cpp serial_port_transport.cpp bridge.cpp)
add_library(trocar::bridge ALIAS trocar_bridge_lib)
target_include_directories(trocar_bridge_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_bridge_lib PUBLIC cxx_std_20)
target_link_libraries(trocar_bridge_lib PUBLIC trocar::bridge_core trocar::service trocar::lcmtypes
                      PRIVATE spdlog::spdlog PkgConfig::LIBSERIALPORT)
trocar_set_warnings(trocar_bridge_lib)

add_executable(trocar_bridge main.cpp)
set_target_properties(trocar_bridge PROPERTIES OUTPUT_NAME trocar-bridge)
target_compile_features(trocar_bridge PRIVATE cxx_std_20)
target_link_libraries(trocar_bridge PRIVATE trocar::bridge CLI11::CLI11)
target_compile_definitions(trocar_bridge PRIVATE TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
trocar_set_warnings(trocar_bridge)
trocar_main_compile_options(trocar_bridge)
