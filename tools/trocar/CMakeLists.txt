# The `trocar` command: query (library from the command line) and demo (the report's experiment).
add_library(trocar_cli STATIC query.cpp experiment.cpp)
add_library(trocar::cli ALIAS trocar_cli)
target_include_directories(trocar_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_cli PUBLIC cxx_std_20)
target_link_libraries(trocar_cli PUBLIC trocar::kinematics PRIVATE trocar::distance trocar::ik trocar::rcm
                      nlohmann_json::nlohmann_json yaml-cpp)
trocar_set_warnings(trocar_cli)

add_executable(trocar main.cpp)
target_compile_features(trocar PRIVATE cxx_std_20)
target_link_libraries(trocar PRIVATE trocar::cli CLI11::CLI11)
target_compile_definitions(trocar PRIVATE TROCAR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
trocar_set_warnings(trocar)

# What `trocar demo` measures on the live system (summary.json from the measured joint states).
add_library(trocar_demo STATIC scenario_observer.cpp)
add_library(trocar::demo ALIAS trocar_demo)
target_include_directories(trocar_demo PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(trocar_demo PUBLIC cxx_std_20)
target_link_libraries(trocar_demo PUBLIC trocar::kinematics trocar::distance trocar::service trocar::lcmtypes
                      PRIVATE trocar::rcm nlohmann_json::nlohmann_json)
trocar_set_warnings(trocar_demo)
target_link_libraries(trocar_cli PRIVATE trocar::planning)  # the approach shared with trocar-planner
# System subcommands (up, down, status, safety, teleop) and the process supervisor `trocar demo` uses too.
target_sources(trocar_cli PRIVATE supervisor.cpp status.cpp system_commands.cpp safety_command.cpp teleop.cpp)
target_link_libraries(trocar_cli PUBLIC trocar::service PRIVATE trocar::model)
# `trocar demo` on the real system: services as processes through the Supervisor, measured by the observer.
target_sources(trocar_demo PRIVATE system_demo.cpp)
target_link_libraries(trocar_demo PRIVATE trocar::cli trocar::model)
target_link_libraries(trocar PRIVATE trocar::demo)
