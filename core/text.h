#pragma once
// Small text helpers shared by the readers of files whose keywords and
// extensions are case-insensitive (BVH, mocap CSV, image and camera files).
#include <algorithm>
#include <filesystem>
#include <string>

namespace egocap {

/// `s` with A-Z turned to a-z; every other byte unchanged (ASCII only: the
/// formats' keywords and extensions are ASCII, a locale must not change them).
inline std::string ascii_lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return c >= 'A' && c <= 'Z' ? static_cast<char>(c - 'A' + 'a') : static_cast<char>(c); });
  return s;
}

/// The extension of `path`, dot included, in lower case: ".png" for "A.PNG".
inline std::string lower_extension(const std::filesystem::path& path) {
  return ascii_lower(path.extension().string());
}

}  // namespace egocap
