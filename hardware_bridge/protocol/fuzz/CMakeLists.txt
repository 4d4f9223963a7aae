# libFuzzer target for the packet parser, built with clang++ directly (the project itself builds with
# g++, and libFuzzer needs clang's -fsanitize=fuzzer), with ASan and UBSan; run briefly by ctest.
find_program(TROCAR_CLANGXX NAMES clang++ clang++-16 clang++-15 clang++-14 DOC "clang++ for the fuzz targets")
set(fuzzer ${PROJECT_BINARY_DIR}/tests/bridge_protocol_fuzzer)
set(protocol_dir ${CMAKE_CURRENT_SOURCE_DIR}/..)
set(fuzz_sources ${CMAKE_CURRENT_SOURCE_DIR}/packet_parser_fuzzer.cpp ${TROCAR_PROTOCOL_CORE_DIR}/trocar_protocol.cpp
                 ${protocol_dir}/src/protocol.cpp)

if(TROCAR_CLANGXX)
  add_custom_command(
    OUTPUT ${fuzzer}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/tests
    COMMAND ${TROCAR_CLANGXX} -std=c++20 -g -O1 -Wall -Wextra -Werror -fsanitize=fuzzer,address,undefined
            -fno-sanitize-recover=undefined -I${TROCAR_PROTOCOL_CORE_DIR} -I${protocol_dir}/include
            -I${PROJECT_SOURCE_DIR}/common/model/include ${fuzz_sources}
            -o ${fuzzer}
    DEPENDS ${fuzz_sources} ${TROCAR_PROTOCOL_CORE_DIR}/trocar_protocol.h ${protocol_dir}/include/trocar/bridge/protocol.hpp
            ${PROJECT_SOURCE_DIR}/common/model/include/trocar/name_in.hpp
    COMMENT "Building bridge_protocol_fuzzer (clang++, libFuzzer, ASan, UBSan)"
    VERBATIM)
  add_custom_target(bridge_protocol_fuzzer ALL DEPENDS ${fuzzer})
  set(TROCAR_FUZZ_RUNS 200000 CACHE STRING "Inputs bridge_protocol_fuzz runs (libFuzzer -runs)")
  add_test(NAME bridge_protocol_fuzz
           COMMAND ${fuzzer} -runs=${TROCAR_FUZZ_RUNS} -max_total_time=60 -seed=1 -max_len=256
                   -print_final_stats=1)
  set_tests_properties(bridge_protocol_fuzz PROPERTIES TIMEOUT 120 ENVIRONMENT
                       "ASAN_OPTIONS=detect_leaks=1;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
else()
  message(STATUS "bridge_protocol_fuzz: clang++ not found, the fuzz test will report itself skipped")
  add_test(NAME bridge_protocol_fuzz
           COMMAND ${CMAKE_COMMAND} -E echo "bridge_protocol_fuzz skipped: clang++ not found (apt-get install clang)")
  set_tests_properties(bridge_protocol_fuzz PROPERTIES SKIP_REGULAR_EXPRESSION "skipped")
endif()
