# The Arduino firmware, built by arduino-mk (trocar_firmware/Makefile) into this build directory:
#   target trocar_firmware_uno  -> <build>/hardware_bridge/firmware/uno/trocar_firmware.{elf,hex}
#   target trocar_firmware_mega -> <build>/hardware_bridge/firmware/mega/trocar_firmware.{elf,hex}
# both part of ALL through the target trocar_firmware.
find_program(TROCAR_AVR_GCC avr-gcc)
find_program(TROCAR_MAKE NAMES gmake make)
set(TROCAR_ARDUINO_MK /usr/share/arduino/Arduino.mk CACHE FILEPATH "arduino-mk's Arduino.mk")
if(NOT TROCAR_AVR_GCC OR NOT TROCAR_MAKE OR NOT EXISTS ${TROCAR_ARDUINO_MK})
  message(WARNING "firmware: avr-gcc, make or ${TROCAR_ARDUINO_MK} missing (scripts/setup.sh installs them); "
                  "the firmware and its tests are not built")
  return()
endif()
get_filename_component(arduino_mk_dir ${TROCAR_ARDUINO_MK} DIRECTORY)

set(sketch ${CMAKE_CURRENT_SOURCE_DIR}/trocar_firmware)
# src/trocar_protocol.{h,cpp} is the one copy of the protocol core; the host library
# (hardware_bridge/protocol) compiles the same files.
set(sketch_files trocar_firmware.ino firmware_main.h firmware_main.cpp servo_driver.h servo_driver.cpp
                 servo_supervisor.h servo_supervisor.cpp pin_map.h src/trocar_protocol.h src/trocar_protocol.cpp
                 Makefile)
list(TRANSFORM sketch_files PREPEND ${sketch}/)

# trocar_add_firmware(<name> <output dir> <make arguments...>)
function(trocar_add_firmware name dir)
  set(out ${CMAKE_CURRENT_BINARY_DIR}/${dir})
  string(JOIN " " make_args ${ARGN})
  add_custom_command(
    OUTPUT ${out}/trocar_firmware.elf ${out}/trocar_firmware.hex
    # arduino-mk is verbose; keep its output in a log and show it only when the build fails.
    COMMAND sh -c "\"$0\" -C \"$1\" -j4 --no-print-directory ARDMK_DIR=\"$2\" OBJDIR=\"$3\" $4 > \"$3.log\" 2>&1 || { cat \"$3.log\"; exit 1; }"
            ${TROCAR_MAKE} ${sketch} ${arduino_mk_dir} ${out} "${make_args}"
    DEPENDS ${sketch_files}
    COMMENT "Building the trocar firmware (${dir}) with arduino-mk; log in ${out}.log"
    VERBATIM)
  add_custom_target(${name} DEPENDS ${out}/trocar_firmware.elf ${out}/trocar_firmware.hex)
  set_target_properties(${name} PROPERTIES TROCAR_ELF ${out}/trocar_firmware.elf TROCAR_HEX ${out}/trocar_firmware.hex)
endfunction()

trocar_add_firmware(trocar_firmware_uno uno BOARD_TAG=uno)
trocar_add_firmware(trocar_firmware_mega mega BOARD_TAG=mega BOARD_SUB=atmega2560)
add_custom_target(trocar_firmware ALL DEPENDS trocar_firmware_uno trocar_firmware_mega)
