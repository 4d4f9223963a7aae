# Hardware bridge: the wire protocol (host library, shared byte for byte with the firmware), the
# Arduino firmware (avr-gcc through arduino-mk) and the simavr harness that runs it on this machine.
option(TROCAR_BUILD_FIRMWARE "Build the Arduino firmware (avr-gcc, arduino-mk) and its simavr harness" ON)

if(TROCAR_BUILD_TESTS)
  # The tests registered below live in this tree; the top level enables testing only after it.
  enable_testing()
endif()

add_subdirectory(protocol)
if(TROCAR_BUILD_FIRMWARE)
  add_subdirectory(firmware)
  add_subdirectory(simavr_harness)
endif()
add_subdirectory(bridge)  # trocar-bridge, the host side (issue 5)
