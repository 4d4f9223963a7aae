# trocar::logtools — streaming reader of lcm-logger files, checked decode of the trocar types,
# and the passes behind `trocar log info` and `trocar log export` (see docs/logs.md).
add_library(trocar_logtools
  src/log_reader.cpp
  src/log_types.cpp
  src/log_info.cpp
  src/log_export.cpp
  src/csv_writer.cpp
  src/log_check.cpp
  src/hands_on_report.cpp
  src/mcap_writer.cpp
  src/mcap_export.cpp)
add_library(trocar::logtools ALIAS trocar_logtools)
target_include_directories(trocar_logtools PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(trocar_logtools PUBLIC cxx_std_20)
# log_types.hpp includes the generated message types; the decode guard and JSON stay private.
target_link_libraries(trocar_logtools PUBLIC trocar::lcmtypes trocar::model PRIVATE trocar::service
                      nlohmann_json::nlohmann_json)
# `trocar log check` (log_check.hpp): bus_auth's key in its API, FK and x_c behind it.
target_link_libraries(trocar_logtools PUBLIC trocar::service_core PRIVATE trocar::kinematics trocar::rcm)
trocar_set_warnings(trocar_logtools)
# `trocar log export --format mcap` (mcap_writer.hpp): zstd chunks, Debian's libzstd-dev (GLOBAL: its
# unit test decompresses the chunks it checks).
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET GLOBAL libzstd)
target_link_libraries(trocar_logtools PRIVATE PkgConfig::ZSTD)
