# Integration tests: real service processes from build/bin over UDP multicast, a unique port per
# test (process.hpp), registered with ctest under the label `integration`. They run RUN_SERIAL:
# they check real-time behaviour (rates, timeouts, 1 s shutdown), which `ctest -j` on a small
# machine would otherwise starve.
include(GoogleTest)

add_library(trocar_integration_support STATIC process.cpp)
target_include_directories(trocar_integration_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_integration_support PUBLIC cxx_std_20)
target_link_libraries(trocar_integration_support PUBLIC trocar::launch_process  # the one spawning helper
                                                        trocar::service  # tests sign what they publish
                                                        GTest::gtest)  # TempDir keeps a failed test's files
trocar_set_warnings(trocar_integration_support)
trocar_test_compile_options(trocar_integration_support)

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
  trocar_test_compile_options(${name})
  gtest_discover_tests(${name} TEST_PREFIX "${name}." WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                       DISCOVERY_TIMEOUT 30 PROPERTIES LABELS integration TIMEOUT ${ARG_TIMEOUT} RUN_SERIAL TRUE
                       ENVIRONMENT "${TROCAR_TEST_ENV}")
endfunction()

trocar_add_integration_test(arm_sim_integration_test arm_sim_integration_test.cpp
                            SERVICES trocar_arm_sim LIBS trocar::model trocar::lcmtypes)
# The incision wall (tissue_t) and the wrist F/T reading through arm_sim's simulated Net F/T (RDT).
trocar_add_integration_test(arm_sim_tissue_test arm_sim_tissue_test.cpp
                            SERVICES trocar_arm_sim LIBS trocar::kinematics trocar::model trocar::lcmtypes)
# trocar-ft-sensor against a SimulatedNetFt in the test process; `trocar ft calibrate` from held poses.
trocar_add_integration_test(ft_sensor_test ft_sensor_test.cpp TIMEOUT 120 SERVICES trocar trocar_ft_sensor trocar_arm_sim
                            LIBS trocar::netft trocar::kinematics trocar::model trocar::lcmtypes)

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
  trocar_test_compile_options(firmware_sim_test)
  gtest_discover_tests(firmware_sim_test TEST_PREFIX "firmware_sim_test." DISCOVERY_TIMEOUT 30
                       PROPERTIES LABELS integration RUN_SERIAL TRUE TIMEOUT 120)
endif()

# trocar-bench runs end to end on small counts (figures are printed, never asserted).
if(TARGET trocar_bench)
  add_test(NAME trocar_bench_quick COMMAND trocar_bench --quick --json)
  set_tests_properties(trocar_bench_quick PROPERTIES RUN_SERIAL TRUE TIMEOUT 300 LABELS bench ENVIRONMENT "${TROCAR_TEST_ENV}"
                       PASS_REGULAR_EXPRESSION "\"ratios\"")
endif()
trocar_add_integration_test(distance_monitor_integration_test distance_monitor_integration_test.cpp SERVICES trocar_distance_monitor trocar_arm_sim LIBS trocar::distance trocar::kinematics trocar::model trocar::lcmtypes)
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
                       ENVIRONMENT "${TROCAR_TEST_ENV}"
                       PASS_REGULAR_EXPRESSION "\"p99_controller_rcm_over_echo\": [0-9]")
endif()
trocar_add_integration_test(planner_integration_test planner_integration_test.cpp SERVICES trocar_planner trocar_rcm_controller trocar_distance_monitor trocar_arm_sim LIBS trocar::lcmtypes)
# The whole system: `trocar demo` end to end, and a stop latched by an incision onto the moving arm.
trocar_add_integration_test(system_test system_test.cpp TIMEOUT 600
                            SERVICES trocar trocar_arm_sim trocar_rcm_controller trocar_distance_monitor trocar_planner
                            LIBS trocar::kinematics trocar::model trocar::lcmtypes nlohmann_json::nlohmann_json)
# trocar view / trocar log view in headless Chromium (docs/view.md); skips when chromium or the npm packages are missing.
trocar_add_integration_test(view_test view_test.cpp TIMEOUT 120
                            SERVICES trocar trocar_arm_sim trocar_rcm_controller trocar_distance_monitor trocar_planner
                            LIBS trocar::view trocar::kinematics trocar::model trocar::lcmtypes nlohmann_json::nlohmann_json
                                 PkgConfig::CPP_HTTPLIB)
# trocar view's server in the test process with plain HTTP clients: the view's threads under TSan.
trocar_add_integration_test(view_server_test view_server_test.cpp
                            LIBS trocar::view trocar::model trocar::lcmtypes nlohmann_json::nlohmann_json
                                 PkgConfig::CPP_HTTPLIB)
# Hands-on RCM on the whole system (issue 11): the simulated hand through arm_sim's Net F/T and trocar-ft-sensor.
trocar_add_integration_test(hands_on_system_test hands_on_system_test.cpp TIMEOUT 420
                            SERVICES trocar trocar_arm_sim trocar_rcm_controller trocar_distance_monitor trocar_planner
                                     trocar_ft_sensor
                            LIBS nlohmann_json::nlohmann_json)
# URDF arms (issue 13): `trocar demo --arm config/arms/panda.urdf` on a short panda scenario, and
# `trocar model export-urdf` loaded back.
trocar_add_integration_test(urdf_arm_test urdf_arm_test.cpp TIMEOUT 180
                            SERVICES trocar trocar_arm_sim trocar_rcm_controller trocar_distance_monitor trocar_planner
                            LIBS trocar::kinematics trocar::model nlohmann_json::nlohmann_json)
# ... and the same demo on the firmware in simavr through trocar-bridge (--arm-backend firmware-sim).
if(TARGET trocar-firmware-sim AND TARGET trocar_firmware_uno AND TARGET trocar_bridge)
  add_dependencies(system_test trocar-firmware-sim trocar_firmware_uno trocar_bridge)
  target_compile_definitions(system_test PRIVATE TROCAR_HAVE_FIRMWARE_SIM=1)
endif()
# `trocar log check` on the demo's recording, on one with a real stop, and on that one doctored (issue 10).
trocar_add_integration_test(log_check_integration_test log_check_integration_test.cpp TIMEOUT 900
                            SERVICES trocar trocar_arm_sim trocar_rcm_controller trocar_distance_monitor trocar_planner
                            LIBS trocar::logtools nlohmann_json::nlohmann_json)
# The `trocar` system subcommands (up, status, safety, teleop, down) against the real services.
trocar_add_integration_test(system_cli_test system_cli_test.cpp
                            SERVICES trocar trocar_arm_sim trocar_distance_monitor trocar_rcm_controller
                            LIBS trocar::cli trocar::service trocar::lcmtypes)
# `trocar teleop --device spacemouse` against a fake spacenavd on $SPNAV_SOCKET (issue 13).
trocar_add_integration_test(spacemouse_integration_test spacemouse_test.cpp SERVICES trocar
                            LIBS trocar::service trocar::lcmtypes)
if(TROCAR_SPNAV_INCLUDE AND TROCAR_SPNAV_LIBRARY)
  target_compile_definitions(spacemouse_integration_test PRIVATE TROCAR_HAVE_SPNAV=1)
endif()
# ... `trocar up --arm-backend firmware-sim` too.
if(TARGET trocar-firmware-sim AND TARGET trocar_firmware_uno AND TARGET trocar_bridge)
  add_dependencies(system_cli_test trocar-firmware-sim trocar_firmware_uno trocar_bridge)
  target_compile_definitions(system_cli_test PRIVATE TROCAR_HAVE_FIRMWARE_SIM=1)
endif()
# Issue 4: a recorded run replayed with lcm-logplayer into a fresh distance monitor, and lcm-spy
# (`trocar spy`) under Xvfb against a running system.
find_program(TROCAR_LCM_LOGGER lcm-logger DOC "LCM logger (liblcm-bin)")
find_program(TROCAR_LCM_LOGPLAYER lcm-logplayer DOC "LCM log player (liblcm-bin)")
if(TROCAR_LCM_LOGGER AND TROCAR_LCM_LOGPLAYER)
  trocar_add_integration_test(replay_test replay_test.cpp TIMEOUT 180
                              SERVICES trocar_arm_sim trocar_rcm_controller trocar_distance_monitor
                              LIBS trocar::lcmtypes trocar::service)
  target_compile_definitions(replay_test PRIVATE TROCAR_LCM_LOGGER="${TROCAR_LCM_LOGGER}"
                             TROCAR_LCM_LOGPLAYER="${TROCAR_LCM_LOGPLAYER}")
else()
  message(STATUS "trocar: lcm-logger or lcm-logplayer not found (package liblcm-bin); skipping replay_test")
endif()
# lcm-spy under Xvfb: needs the types jar, a JDK for the probe plugin, Xvfb, xwd and netpbm.
find_program(TROCAR_XVFB Xvfb DOC "virtual X server (package xvfb)")
find_program(TROCAR_XWD xwd DOC "X window dump (package x11-apps)")
find_program(TROCAR_XWDTOPNM xwdtopnm DOC "netpbm")
find_program(TROCAR_PNMCUT pnmcut DOC "netpbm")
find_program(TROCAR_PNMTOPNG pnmtopng DOC "netpbm")
if(TARGET trocar_lcmtypes_java AND TROCAR_XVFB AND TROCAR_XWD AND TROCAR_XWDTOPNM AND TROCAR_PNMCUT
   AND TROCAR_PNMTOPNG)
  set(spy_probe_src ${CMAKE_CURRENT_SOURCE_DIR}/spy_probe/TrocarSpyProbe.java)
  set(spy_probe_classes ${CMAKE_CURRENT_BINARY_DIR}/spy_probe/classes)
  set(spy_probe_jar ${CMAKE_CURRENT_BINARY_DIR}/spy_probe/trocar_spy_probe.jar)
  add_custom_command(
    OUTPUT ${spy_probe_jar}
    COMMAND ${CMAKE_COMMAND} -E rm -rf ${spy_probe_classes}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${spy_probe_classes}
    COMMAND ${Java_JAVAC_EXECUTABLE} -encoding UTF-8 -classpath ${LCM_JAR} -d ${spy_probe_classes} ${spy_probe_src}
    COMMAND ${Java_JAR_EXECUTABLE} cf ${spy_probe_jar} -C ${spy_probe_classes} .
    DEPENDS ${spy_probe_src}
    COMMENT "javac + jar: the lcm-spy probe plugin of spy_test"
    VERBATIM)
  add_custom_target(trocar_spy_probe_jar DEPENDS ${spy_probe_jar})
  trocar_add_integration_test(spy_test spy_test.cpp TIMEOUT 240
                              SERVICES trocar trocar_arm_sim trocar_rcm_controller trocar_distance_monitor
                              LIBS trocar::lcmtypes)
  add_dependencies(spy_test trocar_spy_probe_jar trocar_lcmtypes_java)
  target_compile_definitions(spy_test PRIVATE TROCAR_SPY_PROBE_JAR="${spy_probe_jar}" TROCAR_XVFB="${TROCAR_XVFB}"
                             TROCAR_XWD="${TROCAR_XWD}" TROCAR_XWDTOPNM="${TROCAR_XWDTOPNM}"
                             TROCAR_PNMCUT="${TROCAR_PNMCUT}" TROCAR_PNMTOPNG="${TROCAR_PNMTOPNG}")
else()
  message(STATUS "trocar: skipping spy_test (needs trocar_lcmtypes.jar, Xvfb, xwd, netpbm: scripts/setup.sh)")
endif()

# `trocar log` on a real lcm-logger recording of trocar-arm-sim (docs/logs.md).
if(TROCAR_LCM_LOGGER)
  trocar_add_integration_test(log_export_integration_test log_export_integration_test.cpp
                              SERVICES trocar_arm_sim LIBS trocar::logtools)
  target_compile_definitions(log_export_integration_test PRIVATE TROCAR_LCM_LOGGER="${TROCAR_LCM_LOGGER}")
  # `trocar log export --format mcap` read back by @mcap/core under node (tools/logtools/mcap_check,
  # `npm ci` by scripts/setup.sh); skips without node or that folder's node_modules.
  find_program(TROCAR_NODE node DOC "node, to run tools/logtools/mcap_check/read_back.mjs")
  trocar_add_integration_test(mcap_export_test mcap_export_test.cpp
                              SERVICES trocar trocar_arm_sim trocar_distance_monitor
                              LIBS trocar::logtools nlohmann_json::nlohmann_json)
  target_compile_definitions(mcap_export_test PRIVATE TROCAR_LCM_LOGGER="${TROCAR_LCM_LOGGER}"
                             TROCAR_NODE="${TROCAR_NODE}")
endif()
# trocar-bridge against the firmware ELF in simavr over the harness pty (hardware_bridge/bridge, issue 5).
if(TARGET trocar-firmware-sim AND TARGET trocar_firmware_uno)
  trocar_add_integration_test(bridge_firmware_test bridge_firmware_test.cpp TIMEOUT 180 SERVICES trocar_bridge
                              LIBS trocar::bridge trocar::lcmtypes nlohmann_json::nlohmann_json)
  get_target_property(trocar_bridge_test_elf trocar_firmware_uno TROCAR_ELF)
  target_compile_definitions(bridge_firmware_test PRIVATE TROCAR_FIRMWARE_SIM="$<TARGET_FILE:trocar-firmware-sim>"
                             TROCAR_FIRMWARE_UNO_ELF="${trocar_bridge_test_elf}")
  add_dependencies(bridge_firmware_test trocar-firmware-sim trocar_firmware_uno)
endif()
# `trocar calibrate` on the firmware ELF in simavr over the harness pty, keys piped on stdin (docs/hardware.md, "Calibration").
if(TARGET trocar-firmware-sim AND TARGET trocar_firmware_uno)
  trocar_add_integration_test(calibrate_test calibrate_test.cpp TIMEOUT 180 SERVICES trocar trocar_bridge
                              LIBS trocar::bridge nlohmann_json::nlohmann_json)
  get_target_property(trocar_calibrate_test_elf trocar_firmware_uno TROCAR_ELF)
  target_compile_definitions(calibrate_test PRIVATE TROCAR_FIRMWARE_SIM="$<TARGET_FILE:trocar-firmware-sim>"
                             TROCAR_FIRMWARE_UNO_ELF="${trocar_calibrate_test_elf}")
  add_dependencies(calibrate_test trocar-firmware-sim trocar_firmware_uno)
endif()
# Issue 10: trocar_test_rogue speaks LCM without the bus key (forged, future-dated, replayed, unicast
# and flooded datagrams; a test tool, not installed), the trusted-bus tests on one host and the
# multi-host test across network namespaces (root only; it skips elsewhere).
add_executable(trocar_test_rogue rogue_sender.cpp)
target_compile_features(trocar_test_rogue PRIVATE cxx_std_20)
target_link_libraries(trocar_test_rogue PRIVATE trocar::service_core trocar::lcmtypes CLI11::CLI11
                                                nlohmann_json::nlohmann_json)
set_target_properties(trocar_test_rogue PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
trocar_set_warnings(trocar_test_rogue)
trocar_add_integration_test(trusted_bus_test trusted_bus_test.cpp TIMEOUT 300
                            SERVICES trocar trocar_arm_sim trocar_rcm_controller trocar_distance_monitor trocar_planner
                                     trocar_test_rogue
                            LIBS trocar::lcmtypes trocar::service trocar::logtools nlohmann_json::nlohmann_json)
# Issue 10: per-run session keys: a recording of one `trocar up` run replayed with lcm-logplayer
# into another run on the same URL is refused as bad_mac (real lcm-logger and lcm-logplayer).
if(TROCAR_LCM_LOGGER AND TROCAR_LCM_LOGPLAYER)
  trocar_add_integration_test(session_test session_test.cpp TIMEOUT 240
                              SERVICES trocar trocar_arm_sim trocar_rcm_controller trocar_distance_monitor
                              LIBS trocar::lcmtypes trocar::service trocar::logtools nlohmann_json::nlohmann_json)
  target_compile_definitions(session_test PRIVATE TROCAR_LCM_LOGPLAYER="${TROCAR_LCM_LOGPLAYER}")
endif()
trocar_add_integration_test(multihost_test multihost_test.cpp TIMEOUT 400
                            SERVICES trocar_arm_sim trocar_rcm_controller trocar_distance_monitor trocar_planner
                                     trocar_test_rogue
                            LIBS trocar::demo trocar::launch trocar::logtools trocar::run trocar::service
                                 trocar::lcmtypes nlohmann_json::nlohmann_json)
# ... both also on the firmware in simavr through trocar-bridge.
if(TARGET trocar-firmware-sim AND TARGET trocar_firmware_uno AND TARGET trocar_bridge)
  foreach(test trusted_bus_test multihost_test)
    add_dependencies(${test} trocar-firmware-sim trocar_firmware_uno trocar_bridge)
    target_compile_definitions(${test} PRIVATE TROCAR_HAVE_FIRMWARE_SIM=1)
  endforeach()
endif()
# Issue 10: one authorised writer per command channel on the real system (a second controller, a
# restarted one, a restarted planner) and `trocar safety clear` against the resulting latch.
trocar_add_integration_test(writer_test writer_test.cpp TIMEOUT 300
                            SERVICES trocar trocar_arm_sim trocar_rcm_controller trocar_distance_monitor trocar_planner
                            LIBS trocar::lcmtypes trocar::service)
# Issue 10: wall-clock steps under libfaketime on one service at a time, and the seeded fault
# campaign (`trocar chaos`, docs/reliability.md) on both arm backends. Both start the system with
# `trocar chaos` (which needs lcm-logger) and check the recordings with `trocar log check`.
if(TROCAR_LCM_LOGGER)
  trocar_add_integration_test(faketime_test faketime_test.cpp TIMEOUT 420
                              SERVICES trocar trocar_arm_sim trocar_rcm_controller trocar_distance_monitor trocar_planner
                              LIBS nlohmann_json::nlohmann_json)
  trocar_add_integration_test(chaos_test chaos_test.cpp TIMEOUT 360
                              SERVICES trocar trocar_arm_sim trocar_rcm_controller trocar_distance_monitor trocar_planner
                              LIBS nlohmann_json::nlohmann_json)
  if(TARGET chaos_test AND TARGET trocar-firmware-sim AND TARGET trocar_firmware_uno AND TARGET trocar_bridge)
    add_dependencies(chaos_test trocar-firmware-sim trocar_firmware_uno trocar_bridge)
    get_target_property(trocar_chaos_elf trocar_firmware_uno TROCAR_ELF)
    target_compile_definitions(chaos_test PRIVATE TROCAR_HAVE_FIRMWARE_SIM=1 TROCAR_FIRMWARE_UNO_ELF="${trocar_chaos_elf}"
                               TROCAR_FIRMWARE_SIM="$<TARGET_FILE:trocar-firmware-sim>")
  endif()
endif()
# docker/Dockerfile's runtime image of this tree, `trocar demo` in a container and docker/compose.yaml's
# services (docs/docker.md). Normal tree only: the image takes build/bin as it is. Skipped (77) where no
# Docker engine can start.
if(NOT TROCAR_SANITIZER)
  add_test(NAME docker_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/docker_test.sh ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
  set_tests_properties(docker_test PROPERTIES LABELS integration RUN_SERIAL TRUE TIMEOUT 900 SKIP_RETURN_CODE 77)
endif()
