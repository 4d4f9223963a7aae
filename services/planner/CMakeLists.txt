# trocar-planner: the scenario runner and the approach planning.
# trocar::scenario_runner — ScenarioRunner, the pure decisions (steps, readiness, what to publish);
# no LCM: tests/unit/scenario_runner_test.cpp drives it with explicit times.
add_library(trocar_scenario_runner STATIC scenario_runner.cpp scenario_steps.cpp)
add_library(trocar::scenario_runner ALIAS trocar_scenario_runner)
target_include_directories(trocar_scenario_runner PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_scenario_runner PUBLIC cxx_std_20)
# trocar::planning for the plan types in the public header (ApproachPlan) and plan_for().
target_link_libraries(trocar_scenario_runner PUBLIC trocar::service_core trocar::model trocar::planning)
trocar_set_warnings(trocar_scenario_runner)

# trocar::planner_service — PlannerNode: ScenarioRunner on LCM with the planning worker thread;
# tests/unit/planner_test.cpp drives it with a manual clock and memq://.
add_library(trocar_planner_lib STATIC planner_node.cpp plan_worker.cpp)
add_library(trocar::planner_service ALIAS trocar_planner_lib)
target_include_directories(trocar_planner_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_planner_lib PUBLIC cxx_std_20)
target_link_libraries(trocar_planner_lib PUBLIC trocar::scenario_runner trocar::service trocar::planning
                      PRIVATE spdlog::spdlog)
trocar_set_warnings(trocar_planner_lib)

add_executable(trocar_planner main.cpp)
set_target_properties(trocar_planner PROPERTIES OUTPUT_NAME trocar-planner)
target_compile_features(trocar_planner PRIVATE cxx_std_20)
target_link_libraries(trocar_planner PRIVATE trocar::planner_service CLI11::CLI11 spdlog::spdlog)
target_compile_definitions(trocar_planner PRIVATE TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
trocar_set_warnings(trocar_planner)
trocar_main_compile_options(trocar_planner)
