# trocar-planner: approach planner and scenario runner. The logic is a library (trocar::planner_service) so
# that tests/unit/planner_test.cpp can drive it with a manual clock and memq://.
add_library(trocar_planner_lib STATIC planner.cpp)
add_library(trocar::planner_service ALIAS trocar_planner_lib)
target_include_directories(trocar_planner_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_planner_lib PUBLIC cxx_std_20)
target_link_libraries(trocar_planner_lib PUBLIC trocar::service trocar::model trocar::kinematics trocar::planning
                      PRIVATE spdlog::spdlog)
trocar_set_warnings(trocar_planner_lib)

add_executable(trocar_planner main.cpp)
set_target_properties(trocar_planner PROPERTIES OUTPUT_NAME trocar-planner)
target_compile_features(trocar_planner PRIVATE cxx_std_20)
target_link_libraries(trocar_planner PRIVATE trocar::planner_service CLI11::CLI11 spdlog::spdlog)
target_compile_definitions(trocar_planner PRIVATE TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
trocar_set_warnings(trocar_planner)
