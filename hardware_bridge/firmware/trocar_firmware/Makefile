# arduino-mk build of the trocar firmware (Debian: arduino-mk, arduino-core-avr, gcc-avr, avr-libc).
#   make                                   # Uno (atmega328p) into build-uno/
#   make BOARD_TAG=mega BOARD_SUB=atmega2560
#   make OBJDIR=/abs/build/dir             # what CMake does, keeping the source tree clean
#   make upload MONITOR_PORT=/dev/ttyACM0  # flash with avrdude
ARDUINO_DIR ?= /usr/share/arduino
ARDMK_DIR ?= /usr/share/arduino
BOARD_TAG ?= uno
TARGET = trocar_firmware
ARDUINO_QUIET ?= 1

# The Debian core does not build without DECIMAL_DIG (its headers predate avr-libc's float.h) and
# needs GNU C++11.
CPPFLAGS += -DDECIMAL_DIG=__DECIMAL_DIG__
CXXFLAGS_STD = -std=gnu++11 -fno-threadsafe-statics -flto

# The protocol core lives in the sketch's src/ folder (the Arduino IDE compiles src/ recursively;
# arduino-mk only the top level unless told). The sketch includes it as "src/trocar_protocol.h".
LOCAL_CPP_SRCS = $(wildcard *.cpp) $(wildcard src/*.cpp)

include $(ARDMK_DIR)/Arduino.mk
