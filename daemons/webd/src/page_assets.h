// The page of the web handheld (daemons/webd/page/), embedded at build time by embed_page.cmake
// so that webd needs no files at run time.
#pragma once

#include <span>
#include <string_view>

namespace metawall::webd {

struct PageAsset {
  std::string_view path;          // "/", "/app.js", "/style.css"
  std::string_view content_type;  // "text/html; charset=utf-8", ...
  std::string_view body;
};

extern const std::span<const PageAsset> kPageAssets;

}  // namespace metawall::webd
