# trocar::bridge_protocol: COBS framing, CRC-16/CCITT-FALSE, packet layouts (the protocol core, C++11,
# in the firmware sketch's src/ folder: one copy, compiled into the firmware and here) and the host's
# C++20 view of them (include/trocar/bridge/protocol.hpp).
set(TROCAR_PROTOCOL_CORE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../firmware/trocar_firmware/src)
add_library(trocar_bridge_protocol ${TROCAR_PROTOCOL_CORE_DIR}/trocar_protocol.cpp src/protocol.cpp)
add_library(trocar::bridge_protocol ALIAS trocar_bridge_protocol)
target_include_directories(trocar_bridge_protocol PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                                         $<BUILD_INTERFACE:${TROCAR_PROTOCOL_CORE_DIR}>)
target_compile_features(trocar_bridge_protocol PUBLIC cxx_std_20)
target_link_libraries(trocar_bridge_protocol PRIVATE trocar::model)  # name_in() for the names of enums
trocar_set_warnings(trocar_bridge_protocol)

if(TROCAR_BUILD_TESTS)
  add_subdirectory(fuzz)
endif()
