# The Python module `trocar` (docs/python.md): pybind11 and numpy from Debian, for Debian's
# /usr/bin/python3 (TROCAR_PYTHON_EXECUTABLE), built into ${PROJECT_BINARY_DIR}/python/trocar so that
# PYTHONPATH=build/python imports it from the build tree; scripts/build.sh makes that the default
# for Debian's python3. Not in the sanitizer trees (an instrumented module needs an instrumented
# interpreter). The static libraries it links must be position-independent.
if(NOT CMAKE_POSITION_INDEPENDENT_CODE)
  message(STATUS "trocar: the Python module needs CMAKE_POSITION_INDEPENDENT_CODE=ON; skipped")
  return()
endif()
set(TROCAR_PYTHON_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python with numpy (Debian's python3-numpy) to build for")
set(Python_EXECUTABLE ${TROCAR_PYTHON_EXECUTABLE})
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 2.6 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(STATUS "trocar: pybind11 not found (Debian package pybind11-dev); the Python module is skipped")
  return()
endif()
execute_process(COMMAND ${Python_EXECUTABLE} -c "import numpy" RESULT_VARIABLE trocar_numpy_missing
                OUTPUT_QUIET ERROR_QUIET)

# No LTO: the static libraries it links are not LTO objects, and the module is not a hot path.
set(CMAKE_INTERPROCEDURAL_OPTIMIZATION OFF)
pybind11_add_module(trocar_python MODULE src/module.cpp src/log_columns.cpp)
set_target_properties(trocar_python PROPERTIES OUTPUT_NAME _trocar
                      LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python/trocar)
target_compile_features(trocar_python PRIVATE cxx_std_20)
target_link_libraries(trocar_python PRIVATE trocar::model trocar::kinematics trocar::distance trocar::ik trocar::rcm
                      trocar::logtools)
trocar_set_warnings(trocar_python)
# The pure-Python part of the package beside the extension, copied at build time.
set(trocar_python_sources ${CMAKE_CURRENT_SOURCE_DIR}/trocar/__init__.py)
add_custom_command(TARGET trocar_python POST_BUILD
                   COMMAND ${CMAKE_COMMAND} -E copy_if_different ${trocar_python_sources} ${PROJECT_BINARY_DIR}/python/trocar/
                   VERBATIM)

if(TROCAR_BUILD_TESTS)
  if(NOT trocar_numpy_missing EQUAL 0)
    message(STATUS "trocar: ${Python_EXECUTABLE} has no numpy (python3-numpy); the Python tests are skipped")
    return()
  endif()
  # pytest (python3-pytest) runs tests/test_trocar.py; a recording from the demo's tests, made by
  # its own fixture with the real services.
  add_test(NAME python_test
           COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python_test PROPERTIES LABELS integration RUN_SERIAL TRUE TIMEOUT 300
                       ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;TROCAR_BUILD_DIR=${PROJECT_BINARY_DIR};TROCAR_SOURCE_DIR=${PROJECT_SOURCE_DIR};TROCAR_KEY_FILE=${PROJECT_BINARY_DIR}/tests/bus.key")
endif()

# read_log's speed against `trocar log export` + numpy and lcm-gen's Python classes, on the recording
# python_test made (figures printed, outputs checked against each other, never a timed assertion).
if(TROCAR_BUILD_TESTS AND trocar_numpy_missing EQUAL 0)
  add_test(NAME python_read_log_bench
           COMMAND sh -c "exec \"$0\" \"$1\" \"$(ls -t \"$2\"/trocar-demo-*.lcm | head -n 1)\" --repeat 3"
                   ${Python_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/bench/read_log_bench.py
                   ${PROJECT_BINARY_DIR}/tests/python_demo)
  set_tests_properties(python_read_log_bench PROPERTIES LABELS bench RUN_SERIAL TRUE TIMEOUT 300 DEPENDS python_test
                       PASS_REGULAR_EXPRESSION "ratio_export_over_read_log"
                       ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;TROCAR_BUILD_DIR=${PROJECT_BINARY_DIR}")
endif()
