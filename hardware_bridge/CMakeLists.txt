# Hardware bridge: the wire protocol (host library; its core is the firmware sketch's src/), the
# Arduino firmware (avr-gcc through arduino-mk) and the simavr harness that runs it on this machine.
option(TROCAR_BUILD_FIRMWARE "Build the Arduino firmware (avr-gcc, arduino-mk) and its simavr harness" ON)

if(TROCAR_BUILD_TESTS)
  # The tests registered below live in this tree; the top level enables testing only after it.
  enable_testing()
endif()

add_subdirectory(protocol)
# The firmware's safety logic (ServoSupervisor: arming, watchdog, clamps, slew; plain C++11, time
# passed in) compiled for the host: tests/unit/bridge_core_test.cpp runs the bridge core against it.
add_library(trocar_firmware_logic STATIC firmware/trocar_firmware/servo_supervisor.cpp)
add_library(trocar::firmware_logic ALIAS trocar_firmware_logic)
target_include_directories(trocar_firmware_logic PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/firmware/trocar_firmware)
target_link_libraries(trocar_firmware_logic PUBLIC trocar::bridge_protocol)
trocar_set_warnings(trocar_firmware_logic)
if(TROCAR_BUILD_FIRMWARE)
  add_subdirectory(firmware)
  add_subdirectory(simavr_harness)
endif()
add_subdirectory(bridge)  # trocar-bridge, the host side (issue 5)
