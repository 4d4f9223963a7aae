# trocar-bridge: LCM joint commands -> calibrated pulses -> the trocar firmware over serial. The logic
# is a library (trocar::bridge: calibration, transports, Bridge) so unit tests drive it with memq://, a
# ManualClock and a fake transport, and `trocar calibrate` reuses the calibration and transports.
find_package(spdlog REQUIRED)
pkg_check_modules(LIBSERIALPORT REQUIRED IMPORTED_TARGET libserialport)

add_library(trocar_bridge_lib STATIC calibration.cpp transport.cpp serial_port_transport.cpp bridge.cpp)
add_library(trocar::bridge ALIAS trocar_bridge_lib)
target_include_directories(trocar_bridge_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_bridge_lib PUBLIC cxx_std_20)
target_link_libraries(trocar_bridge_lib PUBLIC trocar::bridge_protocol trocar::service trocar::model trocar::lcmtypes
                      PRIVATE spdlog::spdlog yaml-cpp PkgConfig::LIBSERIALPORT)
trocar_set_warnings(trocar_bridge_lib)

add_executable(trocar_bridge main.cpp)
set_target_properties(trocar_bridge PROPERTIES OUTPUT_NAME trocar-bridge)
target_compile_features(trocar_bridge PRIVATE cxx_std_20)
target_link_libraries(trocar_bridge PRIVATE trocar::bridge CLI11::CLI11 spdlog::spdlog)
target_compile_definitions(trocar_bridge PRIVATE TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
trocar_set_warnings(trocar_bridge)
