include(GoogleTest)

# The bus key every test process signs and checks with (TROCAR_KEY_FILE in each test's
# environment), made once per build tree, readable by its owner only. string(RANDOM) is no
# cryptographic generator: this key protects nothing but the tests' own buses.
set(TROCAR_TEST_KEY ${PROJECT_BINARY_DIR}/tests/bus.key)
if(NOT EXISTS ${TROCAR_TEST_KEY})
  string(RANDOM LENGTH 64 ALPHABET 0123456789abcdef trocar_test_key)
  file(MAKE_DIRECTORY ${PROJECT_BINARY_DIR}/tests/keytmp)
  file(CHMOD ${PROJECT_BINARY_DIR}/tests/keytmp DIRECTORY_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE)
  file(WRITE ${PROJECT_BINARY_DIR}/tests/keytmp/bus.key "${trocar_test_key}\n")
  file(CHMOD ${PROJECT_BINARY_DIR}/tests/keytmp/bus.key FILE_PERMISSIONS OWNER_READ OWNER_WRITE)
  file(RENAME ${PROJECT_BINARY_DIR}/tests/keytmp/bus.key ${TROCAR_TEST_KEY})
endif()
set(TROCAR_TEST_ENV "TROCAR_KEY_FILE=${TROCAR_TEST_KEY}")

# trocar_test_compile_options(<target>): test code compiles at -O1 in the normal tree too. A test
# TU is mostly gtest and template instantiation, whose -O3 pass costs about 30 % of its compile time
# (16.5 s -> 11.8 s for planner_test on these cores) and buys nothing: the code under test is in
# the libraries and services, which stay at -O3. gcc 12's -Wmaybe-uninitialized is wrong on -O1
# code inside libstdc++ (see cmake/sanitizers.cmake), so it is off here as in the sanitizer trees.
# In the sanitizer trees test code compiles at -O0 (after the variant's -O1, so it wins): the
# instrumented optimiser is the larger part of an ASan TU's time (services/arm_sim/main.cpp: 19.8 s at
# -O1, 12.2 s at -O0 on these cores), and the code under test in the libraries keeps -O1.
function(trocar_test_compile_options target)
  if(NOT TROCAR_SANITIZER)
    target_compile_options(${target} PRIVATE -O1 -Wno-maybe-uninitialized)
  else()
    target_compile_options(${target} PRIVATE -O0)
  endif()
endfunction()

# trocar_add_unit_test(<name> <source> [NO_LCM] LIBS <targets...>): one executable per unit,
# registered with ctest. NO_LCM (the pure service cores) adds the test <name>.links_no_lcm, which
# fails when the executable needs liblcm: a core is tested without the bus.
function(trocar_add_unit_test name source)
  cmake_parse_arguments(ARG "NO_LCM" "" "LIBS" ${ARGN})
  add_executable(${name} ${source})
  target_compile_features(${name} PRIVATE cxx_std_20)
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
  trocar_set_warnings(${name})
  trocar_test_compile_options(${name})
  gtest_discover_tests(${name} TEST_PREFIX "${name}." WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} DISCOVERY_TIMEOUT 30
                       PROPERTIES ENVIRONMENT "${TROCAR_TEST_ENV}")
  if(ARG_NO_LCM)
    add_test(NAME ${name}.links_no_lcm
             COMMAND sh -c "readelf -d \"$1\" | grep NEEDED; ! readelf -d \"$1\" | grep -q 'liblcm'" sh
                     $<TARGET_FILE:${name}>)
  endif()
endfunction()

add_subdirectory(unit)
add_subdirectory(integration)
