include(GoogleTest)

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
  gtest_discover_tests(${name} TEST_PREFIX "${name}." WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} DISCOVERY_TIMEOUT 30)
  if(ARG_NO_LCM)
    add_test(NAME ${name}.links_no_lcm
             COMMAND sh -c "readelf -d \"$1\" | grep NEEDED; ! readelf -d \"$1\" | grep -q 'liblcm'" sh
                     $<TARGET_FILE:${name}>)
  endif()
endfunction()

add_subdirectory(unit)
add_subdirectory(integration)
