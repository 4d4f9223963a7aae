#pragma once

// The page of the view, embedded into the binary at build time (tools/view/web: view.html,
// view.js, and three.js from node_modules, put in by tools/view/embed_assets.cmake), so that the
// live server needs no share directory and `trocar log view` writes one self-contained file.

#include <string>

namespace trocar::view {

//! The whole page: three.js and the view's script inline. `data_json` is the recording the page
//! replays (replay.hpp), or "null" for the live page, which reads /events.
std::string page_html(const std::string& data_json = "null");

//! True when three.js was found at build time (else the page says to run scripts/setup.sh).
bool have_three();

}  // namespace trocar::view
