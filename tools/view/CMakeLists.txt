# `trocar view` and `trocar log view` (docs/view.md).
# trocar::view_core — the pure ViewState (messages in, the page's JSON out); its test links no liblcm.
add_library(trocar_view_core STATIC src/view_state.cpp)
add_library(trocar::view_core ALIAS trocar_view_core)
target_include_directories(trocar_view_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(trocar_view_core PUBLIC cxx_std_20)
target_link_libraries(trocar_view_core PUBLIC trocar::service_core PRIVATE nlohmann_json::nlohmann_json)
trocar_set_warnings(trocar_view_core)

# The page, embedded at build time: web/view.html, web/view.js and three.js from web/node_modules
# (scripts/setup.sh runs npm ci there; without it the page says so).
set(TROCAR_VIEW_WEB ${CMAKE_CURRENT_SOURCE_DIR}/web)
set(TROCAR_VIEW_THREE ${TROCAR_VIEW_WEB}/node_modules/three/build/three.min.js)
set(TROCAR_VIEW_THREE_DEPENDS "")
if(EXISTS ${TROCAR_VIEW_THREE})
  set(TROCAR_VIEW_THREE_DEPENDS ${TROCAR_VIEW_THREE})
else()
  message(WARNING "trocar view: ${TROCAR_VIEW_THREE} missing (run scripts/setup.sh): the page will say so")
endif()
set(TROCAR_VIEW_ASSETS ${CMAKE_CURRENT_BINARY_DIR}/view_assets.inc)
add_custom_command(
  OUTPUT ${TROCAR_VIEW_ASSETS}
  COMMAND ${CMAKE_COMMAND} -DOUT=${TROCAR_VIEW_ASSETS} -DHTML=${TROCAR_VIEW_WEB}/view.html
          -DVIEW=${TROCAR_VIEW_WEB}/view.js -DTHREE=${TROCAR_VIEW_THREE} -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake ${TROCAR_VIEW_WEB}/view.html ${TROCAR_VIEW_WEB}/view.js
          ${TROCAR_VIEW_THREE_DEPENDS}
  COMMENT "Embedding the view's page (tools/view/web)")

# trocar::view — the live server (cpp-httplib, Server-Sent Events), the page and the replay writer.
find_package(Threads REQUIRED)
pkg_check_modules(CPP_HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)  # GLOBAL: view_test links it
add_library(trocar_view STATIC src/view_server.cpp src/page.cpp src/replay.cpp ${TROCAR_VIEW_ASSETS})
add_library(trocar::view ALIAS trocar_view)
target_include_directories(trocar_view PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_compile_features(trocar_view PUBLIC cxx_std_20)
target_link_libraries(trocar_view PUBLIC trocar::view_core trocar::service
                      PRIVATE trocar::logtools PkgConfig::CPP_HTTPLIB nlohmann_json::nlohmann_json Threads::Threads)
trocar_set_warnings(trocar_view)
