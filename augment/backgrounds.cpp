#include "augment/backgrounds.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "core/random.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/text.h"

namespace egocap::augment {

std::string_view to_string(BackgroundKind kind) { return kBackgroundKindNames[static_cast<int>(kind)]; }

BackgroundKind background_kind_from_string(const std::string& s, const std::string& where) {
  for (size_t i = 0; i < kBackgroundKindNames.size(); ++i)
    if (s == kBackgroundKindNames[i]) return static_cast<BackgroundKind>(i);
  throw_input_error(where, "unknown background kind '{}' (expected tiles, wood, concrete, grass or carpet)", s);
}

namespace {

constexpr double kTwoPi = 6.283185307179586;

// Fractal value noise in about [-1, 1]: octaves of uniform noise on coarse
// grids, bicubically upsampled.
cv::Mat fbm(cv::RNG& rng, int side, int base_cells, int octaves, double persistence,
            int interpolation = cv::INTER_CUBIC) {
  cv::Mat acc(side, side, CV_32F, cv::Scalar(0)), small, up;
  double amp = 1, total = 0;
  for (int o = 0; o < octaves; ++o) {
    const int cells = std::min(side, base_cells << o);
    small.create(cells, cells, CV_32F);
    rng.fill(small, cv::RNG::UNIFORM, -1.0, 1.0);
    cv::resize(small, up, cv::Size(side, side), 0, 0, interpolation);
    cv::scaleAdd(up, amp, acc, acc);
    total += amp;
    amp *= persistence;
  }
  acc *= 1.0 / total;
  return acc;
}

// HSV (hue in degrees, in [0, 360); saturation and value in [0, 1]) to BGR
// in [0, 255], in float. The floors were first drawn with a 1×1
// cv::cvtColor(COLOR_HSV2BGR) per pixel, whose call overhead made the grass
// floor ~0.1 s per canvas. This is the same sector formula in the same float
// operations as that scalar path in Debian's OpenCV 4.6, whose AVX2 build
// fuses v·(1 − s·h) into one FMA: hence std::fma there and the plain
// product in the other term (the project builds without -march, so the
// compiler contracts nothing). Checked equal to that call on 9·10⁷ random
// triples; the floors' hashes are pinned in render_test.cpp
// (ProceduralFloorsAreTheBytesOfEarlierVersions).
cv::Vec3f hsv_to_bgr(double h_deg, double s_in, double v_in) {
  const float s = float(s_in), v = float(v_in);
  if (s == 0) return cv::Vec3f(v, v, v) * 255.f;
  float h = std::fmod(float(h_deg) * (6.f / 360.f), 6.f);
  int sector = cvFloor(h);
  h -= float(sector);
  if (static_cast<unsigned>(sector) >= 6u) sector = 0, h = 0.f;
  const float p = v * (1.f - s), q = v * std::fma(-s, h, 1.f), t = v * (1.f - s * (1.f - h));
  switch (sector) {  // (b, g, r)
    case 0: return cv::Vec3f(p, t, v) * 255.f;
    case 1: return cv::Vec3f(p, v, q) * 255.f;
    case 2: return cv::Vec3f(t, v, p) * 255.f;
    case 3: return cv::Vec3f(v, q, p) * 255.f;
    case 4: return cv::Vec3f(v, p, t) * 255.f;
    default: return cv::Vec3f(q, p, v) * 255.f;
  }
}

uchar sat8(double v) { return cv::saturate_cast<uchar>(v); }

cv::Mat tiles(cv::RNG& rng, int side) {
  const int tile = rng.uniform(48, 160);
  const int grout = rng.uniform(2, 7);
  const bool checker = rng.uniform(0.0, 1.0) < 0.4;
  const cv::Vec3f a = hsv_to_bgr(rng.uniform(0.0, 50.0), rng.uniform(0.0, 0.45), rng.uniform(0.55, 0.95));
  const cv::Vec3f b = checker ? hsv_to_bgr(rng.uniform(0.0, 360.0), rng.uniform(0.0, 0.5), rng.uniform(0.15, 0.6)) : a;
  const cv::Vec3f g = hsv_to_bgr(rng.uniform(0.0, 60.0), rng.uniform(0.0, 0.2), rng.uniform(0.3, 0.75));
  const int n = side / tile + 2;
  cv::Mat jitter(n, n, CV_32F);
  rng.fill(jitter, cv::RNG::UNIFORM, -0.08, 0.08);
  cv::Mat fine = fbm(rng, side, 32, 4, 0.6);
  cv::Mat out(side, side, CV_8UC3);
  for (int y = 0; y < side; ++y) {
    const float* f = fine.ptr<float>(y);
    cv::Vec3b* q = out.ptr<cv::Vec3b>(y);
    const int ty = y / tile, iy = y % tile;
    for (int x = 0; x < side; ++x) {
      const int tx = x / tile, ix = x % tile;
      const bool in_grout = ix < grout || iy < grout;
      const cv::Vec3f& c = in_grout ? g : (((tx + ty) & 1) ? b : a);
      const float k = 1.f + (in_grout ? 0.f : jitter.at<float>(ty, tx)) + 0.06f * f[x];
      q[x] = cv::Vec3b(sat8(c[0] * k), sat8(c[1] * k), sat8(c[2] * k));
    }
  }
  return out;
}

cv::Mat wood(cv::RNG& rng, int side) {
  const int plank = rng.uniform(50, 130);
  const double hue = rng.uniform(15.0, 38.0);
  const double sat = rng.uniform(0.35, 0.75), val = rng.uniform(0.35, 0.85);
  const cv::Vec3f base = hsv_to_bgr(hue, sat, val);
  const cv::Vec3f dark = hsv_to_bgr(hue - 5, std::min(1.0, sat + 0.15), val * 0.6);
  cv::Mat warp = fbm(rng, side, 4, 3, 0.5);
  cv::Mat grain = fbm(rng, side, 64, 2, 0.5);
  const int n = side / plank + 2;
  std::vector<float> plank_tone(n), plank_phase(n);
  for (int i = 0; i < n; ++i) {
    plank_tone[i] = float(rng.uniform(-0.12, 0.12));
    plank_phase[i] = float(rng.uniform(0.0, kTwoPi));
  }
  const double freq = rng.uniform(0.05, 0.15);
  cv::Mat out(side, side, CV_8UC3);
  for (int y = 0; y < side; ++y) {
    const float* w = warp.ptr<float>(y);
    const float* gr = grain.ptr<float>(y);
    cv::Vec3b* q = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < side; ++x) {
      const int p = x / plank, ix = x % plank;
      // rings: bands across the plank width, bent by low-frequency noise
      const double ring = 0.5 + 0.5 * std::sin(freq * (ix + 25.0 * w[x]) * 3.0 + plank_phase[p] +
                                               0.01 * y);
      const float t = float(0.55 * ring + 0.15 * gr[x]);
      cv::Vec3f c = base * (1 - t) + dark * t;
      c *= 1.f + plank_tone[p];
      if (ix < 2) c *= 0.45f;  // seam
      q[x] = cv::Vec3b(sat8(c[0]), sat8(c[1]), sat8(c[2]));
    }
  }
  return out;
}

cv::Mat concrete(cv::RNG& rng, int side) {
  const double v = rng.uniform(0.4, 0.75);
  const cv::Vec3f base = hsv_to_bgr(rng.uniform(20.0, 60.0), rng.uniform(0.0, 0.12), v);
  cv::Mat coarse = fbm(rng, side, 6, 5, 0.55);
  cv::Mat speck(side, side, CV_32F);
  rng.fill(speck, cv::RNG::UNIFORM, 0.0, 1.0);
  cv::Mat out(side, side, CV_8UC3);
  for (int y = 0; y < side; ++y) {
    const float* c0 = coarse.ptr<float>(y);
    const float* s = speck.ptr<float>(y);
    cv::Vec3b* q = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < side; ++x) {
      float k = 1.f + 0.18f * c0[x] + 0.06f * (s[x] - 0.5f);
      if (s[x] > 0.995f) k *= 0.55f;       // dark pores
      else if (s[x] < 0.004f) k *= 1.25f;  // bright aggregate
      q[x] = cv::Vec3b(sat8(base[0] * k), sat8(base[1] * k), sat8(base[2] * k));
    }
  }
  return out;
}

cv::Mat grass(cv::RNG& rng, int side) {
  const double hue = rng.uniform(70.0, 110.0);
  cv::Mat patches = fbm(rng, side, 5, 4, 0.5);
  cv::Mat out(side, side, CV_8UC3);
  for (int y = 0; y < side; ++y) {
    const float* p = patches.ptr<float>(y);
    cv::Vec3b* q = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < side; ++x) {
      const cv::Vec3f c = hsv_to_bgr(hue - 25.0 * std::max(0.f, p[x]), 0.55 + 0.2 * p[x], 0.35 + 0.1 * p[x]);
      q[x] = cv::Vec3b(sat8(c[0]), sat8(c[1]), sat8(c[2]));
    }
  }
  // blades: short bright and dark strokes
  const int blades = side * side / 40;
  for (int i = 0; i < blades; ++i) {
    const cv::Point a(rng.uniform(0, side), rng.uniform(0, side));
    const double ang = rng.uniform(0.0, kTwoPi), len = rng.uniform(3.0, 10.0);
    const cv::Point b(a.x + int(len * std::cos(ang)), a.y + int(len * std::sin(ang)));
    const cv::Vec3f c = hsv_to_bgr(hue + rng.uniform(-20.0, 15.0), rng.uniform(0.4, 0.8), rng.uniform(0.2, 0.7));
    cv::line(out, a, b, cv::Scalar(c[0], c[1], c[2]), 1, cv::LINE_8);
  }
  return out;
}

cv::Mat carpet(cv::RNG& rng, int side) {
  const cv::Vec3f a = hsv_to_bgr(rng.uniform(0.0, 360.0), rng.uniform(0.15, 0.6), rng.uniform(0.25, 0.7));
  const cv::Vec3f b = hsv_to_bgr(rng.uniform(0.0, 360.0), rng.uniform(0.1, 0.6), rng.uniform(0.2, 0.8));
  const int pattern = rng.uniform(0, 3);  // 0 plain, 1 stripes, 2 diamonds
  const double period = rng.uniform(24.0, 90.0);
  cv::Mat fibre(side, side, CV_32F);
  rng.fill(fibre, cv::RNG::NORMAL, 0.0, 0.09);
  cv::Mat mottle = fbm(rng, side, 12, 3, 0.5);
  cv::Mat out(side, side, CV_8UC3);
  for (int y = 0; y < side; ++y) {
    const float* f = fibre.ptr<float>(y);
    const float* m = mottle.ptr<float>(y);
    cv::Vec3b* q = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < side; ++x) {
      bool second = false;
      if (pattern == 1) second = std::fmod(x + 0.3 * y, period) < period * 0.25;
      if (pattern == 2) second = std::fmod(std::abs(std::fmod(x, period) - period / 2) +
                                               std::abs(std::fmod(y, period) - period / 2), period) < period * 0.2;
      const cv::Vec3f& c = second ? b : a;
      const float k = 1.f + f[x] + 0.08f * m[x];
      q[x] = cv::Vec3b(sat8(c[0] * k), sat8(c[1] * k), sat8(c[2] * k));
    }
  }
  return out;
}

}  // namespace

cv::Mat render_procedural_background(BackgroundKind kind, uint64_t seed, int side_px) {
  if (side_px < 16 || side_px > 8192)
    throw_input_error("background", "canvas side must be in [16, 8192] px, got {}", side_px);
  cv::RNG rng(splitmix64(seed ^ (0x1234567ull + static_cast<uint64_t>(kind))));
  switch (kind) {
    case BackgroundKind::kTiles: return tiles(rng, side_px);
    case BackgroundKind::kWood: return wood(rng, side_px);
    case BackgroundKind::kConcrete: return concrete(rng, side_px);
    case BackgroundKind::kGrass: return grass(rng, side_px);
    case BackgroundKind::kCarpet: return carpet(rng, side_px);
  }
  return {};
}

nlohmann::json BackgroundRef::to_json() const {
  if (source == Source::kFile) return {{"source", "file"}, {"path", path}};
  return {{"source", "procedural"}, {"kind", std::string(augment::to_string(kind))}, {"seed", seed}};
}

BackgroundRef BackgroundRef::from_json(const nlohmann::json& j, const std::string& where) {
  BackgroundRef r;
  if (!j.is_object() || !j.contains("source") || !j["source"].is_string())
    throw_input_error(where, "background: expected an object with a string 'source'");
  const std::string src = j["source"];
  if (src == "file") {
    if (!j.contains("path") || !j["path"].is_string()) throw_input_error(where, "background: 'path' missing");
    r.source = Source::kFile;
    r.path = j["path"];
  } else if (src == "procedural") {
    if (!j.contains("kind") || !j["kind"].is_string() || !j.contains("seed") || !j["seed"].is_number_unsigned())
      throw_input_error(where, "background: procedural needs 'kind' (string) and 'seed' (unsigned)");
    r.kind = background_kind_from_string(j["kind"], where + ": background.kind");
    r.seed = j["seed"].get<uint64_t>();
  } else {
    throw_input_error(where, "background.source: expected 'procedural' or 'file', got '{}'", src);
  }
  return r;
}

int canvas_side_for(int width_px, int height_px) {
  return static_cast<int>(std::ceil(std::hypot(width_px, height_px))) + 4;
}

namespace {
cv::Mat cover_square(const cv::Mat& img, int side) {
  cv::Mat bgr = img;
  if (bgr.depth() != CV_8U) {
    cv::Mat tmp;
    double scale = bgr.depth() == CV_16U ? 1.0 / 257.0 : (bgr.depth() == CV_32F ? 255.0 : 1.0);
    bgr.convertTo(tmp, CV_8U, scale);
    bgr = tmp;
  }
  if (bgr.channels() == 1) cv::cvtColor(bgr, bgr, cv::COLOR_GRAY2BGR);
  if (bgr.channels() == 4) cv::cvtColor(bgr, bgr, cv::COLOR_BGRA2BGR);
  const double s = double(side) / std::min(bgr.cols, bgr.rows);
  cv::Mat resized;
  cv::resize(bgr, resized, cv::Size(std::max(side, int(std::ceil(bgr.cols * s))),
                                    std::max(side, int(std::ceil(bgr.rows * s)))),
             0, 0, s < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
  const int x0 = (resized.cols - side) / 2, y0 = (resized.rows - side) / 2;
  return resized(cv::Rect(x0, y0, side, side)).clone();
}
}  // namespace

cv::Mat load_background(const BackgroundRef& ref, int canvas_side_px) {
  if (ref.source == BackgroundRef::Source::kProcedural)
    return render_procedural_background(ref.kind, ref.seed, canvas_side_px);
  return cover_square(read_image(ref.path), canvas_side_px);
}

BackgroundLibrary BackgroundLibrary::procedural(int per_kind, uint64_t seed, int side) {
  if (per_kind < 1) throw_input_error("backgrounds", "per-kind count must be >= 1, got {}", per_kind);
  BackgroundLibrary lib;
  lib.side_ = side;
  for (int i = 0; i < per_kind; ++i)
    for (size_t k = 0; k < kBackgroundKindNames.size(); ++k) {
      BackgroundRef r;
      r.kind = static_cast<BackgroundKind>(k);
      r.seed = splitmix64(seed + 1000003ull * i + k) >> 11;  // < 2^53: exact in any JSON reader
      lib.refs_.push_back(r);
    }
  lib.canvases_ = std::make_unique<Canvas[]>(lib.refs_.size());
  lib.description_ = {{"source", "procedural"}, {"per_kind", per_kind}, {"seed", seed}, {"canvas_side_px", side}};
  return lib;
}

BackgroundLibrary BackgroundLibrary::from_folder(const std::filesystem::path& folder, int side) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(folder, ec))
    throw_input_error(folder.string(), "backgrounds folder does not exist or is not a directory");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(folder)) {
    if (!e.is_regular_file()) continue;
    const std::string ext = lower_extension(e.path());
    if (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".tif" || ext == ".tiff" ||
        ext == ".exr" || ext == ".bmp" || ext == ".webp")
      files.push_back(e.path());
  }
  if (files.empty())
    throw_input_error(folder.string(), "no background images (.png, .jpg, .tif, .exr, .bmp, .webp) in the folder");
  std::sort(files.begin(), files.end());
  BackgroundLibrary lib;
  lib.side_ = side;
  nlohmann::json names = nlohmann::json::array();
  for (const auto& f : files) {
    BackgroundRef r;
    r.source = BackgroundRef::Source::kFile;
    r.path = fs::absolute(f).string();
    lib.refs_.push_back(r);
    names.push_back(f.filename().string());
  }
  lib.canvases_ = std::make_unique<Canvas[]>(lib.refs_.size());
  for (size_t i = 0; i < lib.refs_.size(); ++i) lib.canvas(i);
  lib.description_ = {{"source", "folder"}, {"folder", fs::absolute(folder).string()}, {"files", names},
                      {"canvas_side_px", side}};
  return lib;
}

size_t BackgroundLibrary::index_of(const BackgroundRef& ref) const {
  const nlohmann::json want = ref.to_json();
  for (size_t i = 0; i < refs_.size(); ++i)
    if (refs_[i].to_json() == want) return i;
  throw_input_error("backgrounds", "background {} is not in the library", want.dump());
}

const cv::Mat& BackgroundLibrary::canvas(size_t i) const {
  if (i >= refs_.size())
    throw_input_error("backgrounds", "background {} asked of a library of {}", i, refs_.size());
  Canvas& c = canvases_[i];
  // A throwing load leaves the flag unset: the next caller tries again and gets the same error.
  std::call_once(c.once, [&] { c.image = load_background(refs_[i], side_); });
  return c.image;
}

nlohmann::json BackgroundLibrary::describe() const { return description_; }

cv::Matx23d background_transform(int side, const BackgroundPlacement& p, cv::Size out) {
  const double c = (side - 1) * 0.5;
  const double ox = (out.width - 1) * 0.5 + p.offset_x_px, oy = (out.height - 1) * 0.5 + p.offset_y_px;
  const double cs = std::cos(p.angle_rad) * p.scale, sn = std::sin(p.angle_rad) * p.scale;
  const double m = p.mirror ? -1.0 : 1.0;
  // out = R·S·diag(m,1)·(canvas − c) + o
  cv::Matx23d M(cs * m, -sn, 0, sn * m, cs, 0);
  M(0, 2) = ox - (M(0, 0) * c + M(0, 1) * c);
  M(1, 2) = oy - (M(1, 0) * c + M(1, 1) * c);
  return M;
}

void place_background(const cv::Mat& canvas, const BackgroundPlacement& p, cv::Size out, cv::Mat& dst) {
  CV_Assert(canvas.type() == CV_8UC3 && canvas.cols == canvas.rows);
  cv::warpAffine(canvas, dst, background_transform(canvas.cols, p, out), out, cv::INTER_LINEAR, cv::BORDER_REFLECT);
  const bool tinted = p.gain != 1 || p.tint_bgr != std::array<double, 3>{1, 1, 1};
  if (tinted)
    cv::multiply(dst, cv::Scalar(p.gain * p.tint_bgr[0], p.gain * p.tint_bgr[1], p.gain * p.tint_bgr[2]), dst);
}

}  // namespace egocap::augment
