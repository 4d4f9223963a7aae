#include "trocar/view/page.hpp"

#include <string_view>

namespace trocar::view {
namespace {

#include "view_assets.inc"

std::string join(const char* const* pieces) {
  std::string out;
  for (const char* const* p = pieces; *p != nullptr; ++p) out += *p;
  return out;
}

// Puts `value` where `marker` is in `text` (once; the marker is in the template, never in a value).
void put(std::string& text, std::string_view marker, const std::string& value) {
  const std::size_t at = text.find(marker);
  if (at != std::string::npos) text.replace(at, marker.size(), value);
}

}  // namespace

bool have_three() { return assets::kThree_found; }

std::string page_html(const std::string& data_json) {
  std::string html = join(assets::kHtml);
  // "</" cannot end the inline script early: JSON allows "<\/" for it inside strings, and
  // outside strings JSON has no '<'.
  std::string data;
  data.reserve(data_json.size() + 64);
  for (std::size_t i = 0; i < data_json.size(); ++i) {
    if (data_json[i] == '<' && i + 1 < data_json.size() && data_json[i + 1] == '/') {
      data += "<\\/";
      ++i;
    } else {
      data += data_json[i];
    }
  }
  // The data first: three.js and view.js, put in after it, are never searched for a marker.
  put(html, "/*@DATA@*/", data);
  const std::size_t view_at = html.find("/*@VIEW@*/");
  const std::size_t three_at = html.find("/*@THREE@*/");
  if (view_at == std::string::npos || three_at == std::string::npos || three_at > view_at) return html;
  const std::string view = join(assets::kView);
  html.replace(view_at, 10, view);
  html.replace(three_at, 11, join(assets::kThree));
  return html;
}

}  // namespace trocar::view
