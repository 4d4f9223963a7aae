# tools/chaos: `trocar chaos`, a seeded fault campaign on the running system (docs/reliability.md):
# the datagram relay between two LCM buses, the serial relay between the bridge and the firmware
# simulator, libfaketime clock steps, and the campaign that starts the system (tools/launch),
# injects the faults, clears stops as the operator and runs `trocar log check` on the recordings.
add_library(trocar_chaos STATIC src/datagram_relay.cpp src/serial_relay.cpp src/campaign.cpp src/report.cpp
                             src/chaos_command.cpp)
add_library(trocar::chaos ALIAS trocar_chaos)
target_include_directories(trocar_chaos PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(trocar_chaos PUBLIC cxx_std_20)
find_package(Threads REQUIRED)
find_package(spdlog REQUIRED)
target_link_libraries(trocar_chaos PUBLIC trocar::launch PRIVATE trocar::demo trocar::run trocar::service
                      trocar::lcmtypes nlohmann_json::nlohmann_json CLI11::CLI11 spdlog::spdlog
                      trocar::kinematics trocar::distance Threads::Threads)
trocar_set_warnings(trocar_chaos)
