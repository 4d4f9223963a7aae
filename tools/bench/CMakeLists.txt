# trocar-bench: trocar against Orocos KDL and the report's NLopt method (docs/benchmarks.md).
find_package(orocos_kdl REQUIRED)

# Debian's orocos_kdl config (1.5.1) exports no imported target, only the library name in
# orocos_kdl_LIBRARIES; wrap it so its headers come in as SYSTEM (-isystem: their warnings stay
# out of our -Werror build).
if(NOT TARGET trocar_bench_kdl)
  add_library(trocar_bench_kdl INTERFACE)
  find_library(TROCAR_KDL_LIBRARY NAMES ${orocos_kdl_LIBRARIES} orocos-kdl REQUIRED)
  find_path(TROCAR_KDL_INCLUDE_DIR kdl/chain.hpp REQUIRED)
  target_include_directories(trocar_bench_kdl SYSTEM INTERFACE ${TROCAR_KDL_INCLUDE_DIR})
  target_link_libraries(trocar_bench_kdl INTERFACE ${TROCAR_KDL_LIBRARY} Eigen3::Eigen)
endif()

set(trocar_bench_sources main.cpp bench_util.cpp kdl_chain.cpp kdl_ik.cpp fk_jacobian_bench.cpp)
set(trocar_bench_libs trocar::kinematics trocar_bench_kdl nlohmann_json::nlohmann_json CLI11::CLI11)
set(trocar_bench_defs TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# A section is built only when its library target exists; trocar-bench lists what it left out
# under "unavailable_sections".
macro(trocar_bench_section library define)
  if(TARGET ${library})
    list(APPEND trocar_bench_sources ${ARGN})
    list(APPEND trocar_bench_libs ${library})
    list(APPEND trocar_bench_defs TROCAR_BENCH_HAS_${define})
  else()
    message(STATUS "trocar-bench: ${library} not available, ${ARGN} left out")
  endif()
endmacro()
trocar_bench_section(trocar_distance DISTANCE segment_circle_bench.cpp arm_clearance_bench.cpp)
trocar_bench_section(trocar_ik IK ik_bench.cpp)
trocar_bench_section(trocar_rcm RCM rcm_step_bench.cpp)

add_executable(trocar_bench ${trocar_bench_sources})
set_target_properties(trocar_bench PROPERTIES OUTPUT_NAME trocar-bench)
target_compile_features(trocar_bench PRIVATE cxx_std_20)
target_compile_definitions(trocar_bench PRIVATE ${trocar_bench_defs})
target_link_libraries(trocar_bench PRIVATE ${trocar_bench_libs})
trocar_set_warnings(trocar_bench)

# trocar-lcm-echo (the reference round trip: check, sign, publish; --no-auth: bare LCM) and
# trocar-latency-bench (joint state -> command latency through trocar-rcm-controller against it, the
# cost of signing and checking one message, and the controller's overruns; docs/benchmarks.md).
find_package(Threads REQUIRED)
add_executable(trocar_lcm_echo lcm_echo.cpp)
set_target_properties(trocar_lcm_echo PROPERTIES OUTPUT_NAME trocar-lcm-echo)
target_compile_features(trocar_lcm_echo PRIVATE cxx_std_20)
target_link_libraries(trocar_lcm_echo PRIVATE trocar::lcmtypes trocar::service_core CLI11::CLI11)
trocar_set_warnings(trocar_lcm_echo)
if(TARGET trocar_rcm_controller AND TARGET trocar_ik AND TARGET trocar_rcm)
  add_executable(trocar_latency_bench latency_bench.cpp auth_cost.cpp bench_util.cpp)
  set_target_properties(trocar_latency_bench PROPERTIES OUTPUT_NAME trocar-latency-bench)
  target_compile_features(trocar_latency_bench PRIVATE cxx_std_20)
  target_compile_definitions(trocar_latency_bench PRIVATE TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_libraries(trocar_latency_bench PRIVATE trocar_ik trocar_rcm trocar::kinematics trocar::lcmtypes
                        trocar::service nlohmann_json::nlohmann_json CLI11::CLI11 Threads::Threads)
  add_dependencies(trocar_latency_bench trocar_lcm_echo trocar_rcm_controller)
  trocar_set_warnings(trocar_latency_bench)
endif()
