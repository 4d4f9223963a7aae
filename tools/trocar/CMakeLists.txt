# The `trocar` command: query (library from the command line) and demo (the report's experiment).
add_library(trocar_cli STATIC query.cpp experiment.cpp)
add_library(trocar::cli ALIAS trocar_cli)
target_include_directories(trocar_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_cli PUBLIC cxx_std_20)
target_link_libraries(trocar_cli PUBLIC trocar::kinematics trocar::run PRIVATE trocar::distance trocar::ik trocar::rcm
                      nlohmann_json::nlohmann_json yaml-cpp)
trocar_set_warnings(trocar_cli)

add_executable(trocar main.cpp)
target_compile_features(trocar PRIVATE cxx_std_20)
target_link_libraries(trocar PRIVATE trocar::cli CLI11::CLI11)
target_compile_definitions(trocar PRIVATE TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
trocar_set_warnings(trocar)
trocar_main_compile_options(trocar)

# What `trocar demo` measures on the live system (summary.json from the measured joint states).
add_library(trocar_demo STATIC scenario_observer.cpp)
add_library(trocar::demo ALIAS trocar_demo)
target_include_directories(trocar_demo PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_demo PUBLIC cxx_std_20)
target_link_libraries(trocar_demo PUBLIC trocar::kinematics trocar::distance trocar::run trocar::service
                      trocar::lcmtypes PRIVATE trocar::rcm nlohmann_json::nlohmann_json)
trocar_set_warnings(trocar_demo)
target_link_libraries(trocar_cli PRIVATE trocar::planning)  # the approach shared with trocar-planner
# System subcommands (up, down, status, safety, teleop); what they start comes from tools/launch.
target_sources(trocar_cli PRIVATE status.cpp system_commands.cpp safety_command.cpp teleop.cpp keys_command.cpp)
# `trocar teleop --device spacemouse` (issue 13): the mapping core (no LCM, tests/unit/spacemouse_test.cpp)
# and libspnav (Debian libspnav-dev) for the device; without it --device spacemouse says so.
add_library(trocar_spacemouse_core STATIC spacemouse.cpp)
add_library(trocar::spacemouse_core ALIAS trocar_spacemouse_core)
target_include_directories(trocar_spacemouse_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_spacemouse_core PUBLIC cxx_std_20)
target_link_libraries(trocar_spacemouse_core PUBLIC trocar::model PRIVATE yaml-cpp)
trocar_set_warnings(trocar_spacemouse_core)
target_link_libraries(trocar_cli PRIVATE trocar::spacemouse_core)
find_path(TROCAR_SPNAV_INCLUDE spnav.h DOC "libspnav header (package libspnav-dev)")
find_library(TROCAR_SPNAV_LIBRARY spnav DOC "libspnav (package libspnav-dev)")
if(TROCAR_SPNAV_INCLUDE AND TROCAR_SPNAV_LIBRARY)
  set_property(SOURCE teleop.cpp APPEND PROPERTY COMPILE_DEFINITIONS TROCAR_HAVE_SPNAV=1)
  target_include_directories(trocar_cli SYSTEM PRIVATE ${TROCAR_SPNAV_INCLUDE})
  target_link_libraries(trocar_cli PRIVATE ${TROCAR_SPNAV_LIBRARY})
else()
  message(STATUS "trocar: libspnav not found (package libspnav-dev): trocar teleop --device spacemouse disabled")
endif()
target_link_libraries(trocar_cli PUBLIC trocar::service trocar::launch PRIVATE trocar::model)
# `trocar demo` on the real system: services as processes through the Supervisor, measured by the observer.
target_sources(trocar_demo PRIVATE system_demo.cpp hands_on_compare.cpp)
target_link_libraries(trocar_demo PRIVATE trocar::cli trocar::model)
target_link_libraries(trocar PRIVATE trocar::demo)
# `trocar record` (lcm-logger on a running system) and `trocar spy` (lcm-spy with the types jar).
target_sources(trocar_cli PRIVATE record.cpp spy.cpp)
set_source_files_properties(spy.cpp PROPERTIES COMPILE_DEFINITIONS TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# `trocar log info|export|plot|reanalyze` (docs/logs.md): the reader/export library in tools/logtools
# and the subcommands here; `trocar demo` calls plot_log() after writing summary.json.
add_subdirectory(${CMAKE_CURRENT_SOURCE_DIR}/../logtools ${CMAKE_CURRENT_BINARY_DIR}/logtools)
add_library(trocar_log_cli STATIC log_command.cpp log_plot.cpp log_reanalyze.cpp)
add_library(trocar::log_cli ALIAS trocar_log_cli)
target_include_directories(trocar_log_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_log_cli PUBLIC cxx_std_20)
target_compile_definitions(trocar_log_cli PRIVATE TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(trocar_log_cli PUBLIC trocar::logtools PRIVATE trocar::kinematics trocar::distance trocar::rcm
                      trocar::run trocar::model trocar::launch_process CLI11::CLI11 nlohmann_json::nlohmann_json)
trocar_set_warnings(trocar_log_cli)
target_link_libraries(trocar PRIVATE trocar::log_cli)
target_link_libraries(trocar_demo PRIVATE trocar::log_cli)
# Export throughput vs `cat` (docs/benchmarks.md, "trocar log export"); not run by the tests.
add_executable(trocar_log_bench ${CMAKE_CURRENT_SOURCE_DIR}/../logtools/bench/log_export_bench.cpp)
target_link_libraries(trocar_log_bench PRIVATE trocar::logtools)
trocar_set_warnings(trocar_log_bench)
# `trocar calibrate` (issue 5): jogs the servos through the bridge protocol, writes config/calibration/*.yaml.
target_sources(trocar_cli PRIVATE calibrate.cpp)
# `trocar model export-urdf` (issue 13): the URDF writer in common/model.
target_sources(trocar_cli PRIVATE model_command.cpp)
target_link_libraries(trocar_cli PRIVATE trocar::bridge CLI11::CLI11)
# `trocar ft calibrate|sim` (issue 11): the Net F/T library in common/netft.
target_sources(trocar_cli PRIVATE ft_command.cpp)
target_link_libraries(trocar_cli PUBLIC trocar::netft)  # ft_command.hpp includes tool_load.hpp
# `trocar chaos` (docs/reliability.md): the fault campaign library in tools/chaos.
add_subdirectory(${CMAKE_CURRENT_SOURCE_DIR}/../chaos ${CMAKE_CURRENT_BINARY_DIR}/chaos)
target_link_libraries(trocar PRIVATE trocar::chaos)
# `trocar view` and `trocar log view` (docs/view.md): the library in tools/view.
target_sources(trocar_cli PRIVATE view_command.cpp)
target_link_libraries(trocar_cli PRIVATE trocar::view)
target_link_libraries(trocar_demo PRIVATE trocar::view)  # trocar demo --view
