#pragma once
// The page's files (viewer/web/), compiled into the binary at build time by
// viewer/embed_web.cmake: the viewer serves them from memory, so a running
// viewer needs no install folder, no CDN and no network.

#include <string_view>

namespace egocap::viewer {

struct WebAsset {
  std::string_view name;          ///< file name in viewer/web/, e.g. "app.js"
  std::string_view content_type;  ///< e.g. "text/javascript; charset=utf-8"
  std::string_view bytes;
};

/// The file named `name` (exact match; no folders), or null.
const WebAsset* find_web_asset(std::string_view name);

}  // namespace egocap::viewer
