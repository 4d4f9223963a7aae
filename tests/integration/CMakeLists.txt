# Integration tests: real service processes from build/bin over UDP multicast, a unique port per
# test (process.hpp), registered with ctest under the label `integration`. They run RUN_SERIAL:
# they check real-time behaviour (rates, timeouts, 1 s shutdown), which `ctest -j` on a small
# machine would otherwise starve.
include(GoogleTest)

add_library(trocar_integration_support STATIC process.cpp)
target_include_directories(trocar_integration_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_integration_support PUBLIC cxx_std_20)
trocar_set_warnings(trocar_integration_support)

set(TROCAR_TEST_LOG_DIR ${CMAKE_CURRENT_BINARY_DIR}/logs)
file(MAKE_DIRECTORY ${TROCAR_TEST_LOG_DIR})

# trocar_add_integration_test(<name> <source> [TIMEOUT <s, default 60>] SERVICES <executable targets...>
#                             LIBS <targets...>):
# each service's path reaches the test as <TARGET>_EXE (e.g. TROCAR_ARM_SIM_EXE), process output
# goes to build/tests/integration/logs/<test>.log.
function(trocar_add_integration_test name source)
  cmake_parse_arguments(ARG "" "TIMEOUT" "SERVICES;LIBS" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 60)
  endif()
  add_executable(${name} ${source})
  target_compile_features(${name} PRIVATE cxx_std_20)
  target_link_libraries(${name} PRIVATE trocar_integration_support ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                             TROCAR_TEST_LOG_DIR="${TROCAR_TEST_LOG_DIR}")
  foreach(service IN LISTS ARG_SERVICES)
    string(TOUPPER ${service} upper)
    target_compile_definitions(${name} PRIVATE ${upper}_EXE="$<TARGET_FILE:${service}>")
    add_dependencies(${name} ${service})
  endforeach()
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
  trocar_set_warnings(${name})
  gtest_discover_tests(${name} TEST_PREFIX "${name}." WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                       DISCOVERY_TIMEOUT 30 PROPERTIES LABELS integration TIMEOUT ${ARG_TIMEOUT} RUN_SERIAL TRUE)
endfunction()

trocar_add_integration_test(arm_sim_integration_test arm_sim_integration_test.cpp
                            SERVICES trocar_arm_sim LIBS trocar::model trocar::lcmtypes)

# The firmware ELF in simavr, driven over its pty. Real time, so its cases run one at a time.
if(TARGET trocar-firmware-sim AND TARGET trocar_firmware_uno AND TARGET trocar_firmware_mega)
  add_executable(firmware_sim_test firmware_sim_test.cpp)
  target_compile_features(firmware_sim_test PRIVATE cxx_std_20)
  target_link_libraries(firmware_sim_test PRIVATE trocar::bridge_protocol nlohmann_json::nlohmann_json GTest::gtest
                                                  GTest::gtest_main)
  get_target_property(trocar_uno_elf trocar_firmware_uno TROCAR_ELF)
  get_target_property(trocar_mega_elf trocar_firmware_mega TROCAR_ELF)
  target_compile_definitions(firmware_sim_test PRIVATE TROCAR_FIRMWARE_SIM="$<TARGET_FILE:trocar-firmware-sim>"
                             TROCAR_FIRMWARE_UNO_ELF="${trocar_uno_elf}" TROCAR_FIRMWARE_MEGA_ELF="${trocar_mega_elf}")
  add_dependencies(firmware_sim_test trocar-firmware-sim trocar_firmware_uno trocar_firmware_mega)
  set_target_properties(firmware_sim_test PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
  trocar_set_warnings(firmware_sim_test)
  gtest_discover_tests(firmware_sim_test TEST_PREFIX "firmware_sim_test." DISCOVERY_TIMEOUT 30
                       PROPERTIES LABELS integration RUN_SERIAL TRUE TIMEOUT 120)
endif()

# trocar-bench runs end to end on small counts (figures are printed, never asserted).
if(TARGET trocar_bench)
  add_test(NAME trocar_bench_quick COMMAND trocar_bench --quick --json)
  set_tests_properties(trocar_bench_quick PROPERTIES RUN_SERIAL TRUE TIMEOUT 300 LABELS bench
                       PASS_REGULAR_EXPRESSION "\"ratios\"")
endif()
trocar_add_integration_test(distance_monitor_integration_test distance_monitor_integration_test.cpp SERVICES trocar_distance_monitor trocar_arm_sim LIBS trocar::kinematics trocar::model trocar::lcmtypes)
trocar_add_integration_test(rcm_controller_integration_test rcm_controller_integration_test.cpp SERVICES trocar_rcm_controller trocar_arm_sim LIBS trocar::lcmtypes)
# distance_monitor_integration_test also kills a real controller ("controller lost").
add_dependencies(distance_monitor_integration_test trocar_rcm_controller)
target_compile_definitions(distance_monitor_integration_test PRIVATE
                           TROCAR_RCM_CONTROLLER_EXE="$<TARGET_FILE:trocar_rcm_controller>")
# Bad input on every subscribed channel of arm_sim, rcm_controller and distance_monitor at once.
trocar_add_integration_test(bad_input_test bad_input_test.cpp
                            SERVICES trocar_arm_sim trocar_rcm_controller trocar_distance_monitor
                            LIBS trocar::model trocar::lcmtypes trocar::service)
# trocar-latency-bench end to end on 1 s / 2 s windows (figures printed, never asserted).
if(TARGET trocar_latency_bench)
  add_test(NAME trocar_latency_bench_quick COMMAND trocar_latency_bench --quick --json)
  set_tests_properties(trocar_latency_bench_quick PROPERTIES RUN_SERIAL TRUE TIMEOUT 120 LABELS bench
                       PASS_REGULAR_EXPRESSION "\"p99_controller_rcm_over_echo\": [0-9]")
endif()
trocar_add_integration_test(planner_integration_test planner_integration_test.cpp SERVICES trocar_planner trocar_rcm_controller trocar_distance_monitor trocar_arm_sim LIBS trocar::lcmtypes)
# The whole system: `trocar demo` end to end, and a stop latched by an incision onto the moving arm.
trocar_add_integration_test(system_test system_test.cpp TIMEOUT 600
                            SERVICES trocar trocar_arm_sim trocar_rcm_controller trocar_distance_monitor trocar_planner
                            LIBS trocar::kinematics trocar::model trocar::lcmtypes nlohmann_json::nlohmann_json)
# The `trocar` system subcommands (up, status, safety, teleop, down) against the real services.
trocar_add_integration_test(system_cli_test system_cli_test.cpp
                            SERVICES trocar trocar_arm_sim trocar_distance_monitor trocar_rcm_controller
                            LIBS trocar::cli trocar::service trocar::lcmtypes)
