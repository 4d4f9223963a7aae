# trocar-distance-monitor: clearance and joint-limit monitoring with a latched safety stop.
# trocar::monitor_core holds every decision and links no LCM (tests/unit/monitor_core_test.cpp);
# trocar::distance_monitor is the thin LCM node (tests/unit/distance_monitor_test.cpp, memq://).
add_library(trocar_monitor_core STATIC monitor_core.cpp monitor_evaluation.cpp monitor_incision.cpp)
add_library(trocar::monitor_core ALIAS trocar_monitor_core)
target_include_directories(trocar_monitor_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_monitor_core PUBLIC cxx_std_20)
target_link_libraries(trocar_monitor_core PUBLIC trocar::service_core trocar::distance trocar::kinematics
                      trocar::model PRIVATE trocar::rcm)
trocar_set_warnings(trocar_monitor_core)

add_library(trocar_distance_monitor_lib STATIC distance_monitor.cpp)
add_library(trocar::distance_monitor ALIAS trocar_distance_monitor_lib)
target_include_directories(trocar_distance_monitor_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_distance_monitor_lib PUBLIC cxx_std_20)
target_link_libraries(trocar_distance_monitor_lib PUBLIC trocar::monitor_core trocar::service
                      PRIVATE spdlog::spdlog)
trocar_set_warnings(trocar_distance_monitor_lib)

add_executable(trocar_distance_monitor main.cpp)
set_target_properties(trocar_distance_monitor PROPERTIES OUTPUT_NAME trocar-distance-monitor)
target_compile_features(trocar_distance_monitor PRIVATE cxx_std_20)
target_link_libraries(trocar_distance_monitor PRIVATE trocar::distance_monitor CLI11::CLI11)
target_compile_definitions(trocar_distance_monitor PRIVATE TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
trocar_set_warnings(trocar_distance_monitor)
trocar_main_compile_options(trocar_distance_monitor)
