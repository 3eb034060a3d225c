#pragma once
// Floor-like backgrounds for compositing. The paper used random floor photos
// from Flickr (the fisheye cameras mostly see the ground); a lab starting out
// has none, so the workbench renders its own default set procedurally — tiles,
// wood, concrete, grass, carpet — each fully determined by (kind, seed). A
// user folder of images (any format OpenImageIO reads) can replace them.
//
// Every background lives on a square "canvas" of `canvas_side_px` pixels (a
// user image is resized to cover it with cv::INTER_AREA and centre-cropped), so
// that a placement — rotation about the canvas centre, scale ≥ 1, offset,
// mirror — always covers the output image (side ≥ output diagonal).

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

namespace egocap::augment {

enum class BackgroundKind { kTiles = 0, kWood, kConcrete, kGrass, kCarpet };
constexpr std::array<std::string_view, 5> kBackgroundKindNames = {"tiles", "wood", "concrete",
                                                                  "grass", "carpet"};
std::string_view to_string(BackgroundKind kind);
/// InputError "<where>: unknown background kind '<s>' (expected tiles, wood, ...)".
BackgroundKind background_kind_from_string(const std::string& s, const std::string& where);

/// Renders a square BGR 8-bit texture of `side_px` pixels. Deterministic in
/// (kind, seed, side_px).
cv::Mat render_procedural_background(BackgroundKind kind, uint64_t seed, int side_px);

/// Which background a sample used (stored in its parameters).
struct BackgroundRef {
  enum class Source { kProcedural, kFile } source = Source::kProcedural;
  BackgroundKind kind = BackgroundKind::kTiles;  ///< kProcedural
  uint64_t seed = 0;                             ///< kProcedural
  std::string path;                              ///< kFile: as given (absolute or relative to the cwd)
  nlohmann::json to_json() const;
  static BackgroundRef from_json(const nlohmann::json& j, const std::string& where);
};

/// Smallest canvas side covering a w×h output under any rotation.
int canvas_side_for(int width_px, int height_px);

/// Loads (file) or renders (procedural) the canvas of a reference.
cv::Mat load_background(const BackgroundRef& ref, int canvas_side_px);

/// A set of backgrounds, shared by the workers. A procedural canvas is rendered
/// the first time a sample asks for it (once, whichever thread asks first), so
/// that a job starts at once, a small job renders only what it draws and a
/// finished job's rerun renders nothing; the bytes are the same, each canvas
/// being determined by its reference. A folder's images are read up front, so
/// that an unreadable file fails the job before its first sample.
class BackgroundLibrary {
 public:
  /// The default set: `per_kind` seeds of each kind, seeds derived from `seed`.
  static BackgroundLibrary procedural(int per_kind, uint64_t seed, int canvas_side_px);
  /// Every image file in `folder` (sorted by name; .png .jpg .jpeg .tif .tiff
  /// .exr .bmp .webp). InputError if the folder is missing or has no images.
  static BackgroundLibrary from_folder(const std::filesystem::path& folder, int canvas_side_px);

  size_t size() const { return refs_.size(); }
  const BackgroundRef& ref(size_t i) const { return refs_[i]; }
  /// The i-th canvas (rendered or read on first use; thread-safe).
  const cv::Mat& canvas(size_t i) const;
  /// Index of `ref` in the library; InputError if it is not one of them.
  size_t index_of(const BackgroundRef& ref) const;
  int canvas_side_px() const { return side_; }
  /// A stable description of the library for job parameters.
  nlohmann::json describe() const;

 private:
  struct Canvas {
    std::once_flag once;
    cv::Mat image;
  };
  int side_ = 0;
  std::vector<BackgroundRef> refs_;
  std::unique_ptr<Canvas[]> canvases_;  // one per reference; once_flag does not move, so not a vector
  nlohmann::json description_;
};

/// How a background canvas is laid under one sample.
struct BackgroundPlacement {
  double angle_rad = 0;     ///< rotation about the canvas centre
  double scale = 1;         ///< ≥ 1 (zoom in)
  double offset_x_px = 0;   ///< shift of the canvas centre from the output centre, output pixels
  double offset_y_px = 0;
  bool mirror = false;
  double gain = 1;          ///< brightness factor
  std::array<double, 3> tint_bgr{1, 1, 1};  ///< per-channel factors
};

/// out = M·canvas of a placement (rotation about the canvas centre, scale,
/// mirror, offset), for a canvas of `canvas_side_px` and an output of size `out`.
cv::Matx23d background_transform(int canvas_side_px, const BackgroundPlacement& placement, cv::Size out);

/// Renders the placed background into `dst` (BGR 8-bit, `out` size, reused).
void place_background(const cv::Mat& canvas, const BackgroundPlacement& placement, cv::Size out,
                      cv::Mat& dst);

}  // namespace egocap::augment
