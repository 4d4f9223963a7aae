cmake_minimum_required(VERSION 3.22)
project(trocar VERSION 0.1.0 LANGUAGES CXX)

option(TROCAR_STRICT "Treat compiler warnings as errors" OFF)
option(TROCAR_BUILD_TESTS "Build the unit and integration tests" ON)
option(TROCAR_BUILD_BENCHMARKS "Build trocar-bench (compares against Orocos KDL and NLopt)" ON)

# TROCAR_SANITIZE=address|thread: the sanitizer variants (cmake/sanitizers.cmake).
include(${PROJECT_SOURCE_DIR}/cmake/sanitizers.cmake)

option(TROCAR_PYTHON "Build the Python module trocar (python/, docs/python.md; not in the sanitizer trees)" ON)
# The Python module links the project's static libraries into a shared object, so they are
# position-independent in the normal tree; -fno-semantic-interposition keeps gcc's inlining of
# global functions that -fPIC alone gives up (no library here is interposed).
if(TROCAR_PYTHON AND NOT TROCAR_SANITIZER)
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
  add_compile_options($<$<COMPILE_LANGUAGE:CXX>:-fno-semantic-interposition>)
endif()

set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)

# Warnings are a per-target property: every trocar target calls trocar_set_warnings().
function(trocar_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor)
  if(TROCAR_STRICT)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  trocar_apply_sanitizer(${target})
endfunction()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(NLopt REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LCM REQUIRED IMPORTED_TARGET lcm)

add_subdirectory(lcmtypes)
add_subdirectory(common)
add_subdirectory(services)
add_subdirectory(hardware_bridge)
add_subdirectory(tools)

if(TROCAR_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
# The Python module (python/, docs/python.md); after tests/, whose bus key its test uses.
if(TROCAR_PYTHON AND NOT TROCAR_SANITIZER)
  add_subdirectory(python)
endif()
