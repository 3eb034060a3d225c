#include "augment/render.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "core/random.h"
#include "core/error.h"
#include "core/json_io.h"

namespace egocap::augment {

using nlohmann::json;

namespace {

double num(const json& j, const char* key, const std::string& where) {
  if (!j.contains(key) || !j[key].is_number()) throw_input_error(where, "field '{}' missing or not a number", key);
  return j[key].get<double>();
}
bool flag(const json& j, const char* key, const std::string& where) {
  if (!j.contains(key) || !j[key].is_boolean()) throw_input_error(where, "field '{}' missing or not a boolean", key);
  return j[key].get<bool>();
}

}  // namespace

// --- settings ----------------------------------------------------------------

void AugmentSettings::validate(const std::string& where) const {
  if (output.width < 16 || output.height < 16 || output.width > 8192 || output.height > 8192)
    throw_input_error(where, "output size must be within 16..8192 px, got {}x{}", output.width, output.height);
  key.validate(where);
  recolour.validate(where);
}

json AugmentSettings::to_json() const {
  json k = {{"key_bgr", {key.key_bgr[0], key.key_bgr[1], key.key_bgr[2]}},
            {"t_background", key.t_background},
            {"t_foreground", key.t_foreground},
            {"plate_ratio_fraction", key.plate_ratio_fraction},
            {"plate_downscale", key.plate_downscale},
            {"min_plate_difference", key.min_plate_difference},
            {"morph_radius_px", key.morph_radius_px},
            {"min_component_area_px", key.min_component_area_px},
            {"edge_band_px", key.edge_band_px},
            {"guided_radius_px", key.guided_radius_px},
            {"guided_eps", key.guided_eps},
            {"suppress_spill", key.suppress_spill},
            {"unmix_foreground", key.unmix_foreground},
            {"unmix_snap", key.unmix_snap},
            {"unmix_min_sin2", key.unmix_min_sin2},
            {"circle_margin_px", key.circle_margin_px}};
  if (key.circle) k["circle"] = {key.circle->cx_px, key.circle->cy_px, key.circle->radius_px};
  json r = {{"clusters", recolour.clusters},
            {"max_cluster_samples", recolour.max_cluster_samples},
            {"lightness_weight", recolour.lightness_weight},
            {"min_alpha", recolour.min_alpha},
            {"shading_radius_px", recolour.shading_radius_px},
            {"shading_eps", recolour.shading_eps},
            {"skin_l", {recolour.skin_min_l, recolour.skin_max_l}},
            {"skin_chroma", {recolour.skin_min_chroma, recolour.skin_max_chroma}},
            {"skin_hue_deg", {recolour.skin_min_hue_deg, recolour.skin_max_hue_deg}}};
  return {{"output", {output.width, output.height}}, {"key", k}, {"recolour", r}};
}

AugmentSettings AugmentSettings::from_json(const json& j, const std::string& where) {
  AugmentSettings s;
  const std::string w = where + ": settings";
  if (!j.is_object() || !j.contains("output") || !j.contains("key") || !j.contains("recolour"))
    throw_input_error(w, "expected an object with 'output', 'key' and 'recolour'");
  s.output = cv::Size(j["output"].at(0).get<int>(), j["output"].at(1).get<int>());
  const json& k = j["key"];
  for (int c = 0; c < 3; ++c) s.key.key_bgr[c] = cv::saturate_cast<uchar>(k.at("key_bgr").at(c).get<int>());
  s.key.t_background = num(k, "t_background", w);
  s.key.t_foreground = num(k, "t_foreground", w);
  s.key.plate_ratio_fraction = num(k, "plate_ratio_fraction", w);
  s.key.plate_downscale = int(num(k, "plate_downscale", w));
  s.key.min_plate_difference = num(k, "min_plate_difference", w);
  s.key.morph_radius_px = int(num(k, "morph_radius_px", w));
  s.key.min_component_area_px = num(k, "min_component_area_px", w);
  s.key.edge_band_px = int(num(k, "edge_band_px", w));
  s.key.guided_radius_px = int(num(k, "guided_radius_px", w));
  s.key.guided_eps = num(k, "guided_eps", w);
  s.key.suppress_spill = flag(k, "suppress_spill", w);
  // absent in documents written before foreground unmixing existed
  s.key.unmix_foreground = k.contains("unmix_foreground") ? flag(k, "unmix_foreground", w) : false;
  // absent in documents written before the band's plane fit (session 6): those
  // samples were keyed with the colour-difference unmixing alone (sin² ≤ 1 always)
  s.key.unmix_min_sin2 = k.contains("unmix_min_sin2") ? num(k, "unmix_min_sin2", w) : 1.0;
  if (k.contains("unmix_snap")) s.key.unmix_snap = num(k, "unmix_snap", w);
  s.key.circle_margin_px = num(k, "circle_margin_px", w);
  if (k.contains("circle"))
    s.key.circle = ImageCircle{k["circle"].at(0).get<double>(), k["circle"].at(1).get<double>(),
                               k["circle"].at(2).get<double>()};
  const json& r = j["recolour"];
  s.recolour.clusters = int(num(r, "clusters", w));
  s.recolour.max_cluster_samples = int(num(r, "max_cluster_samples", w));
  s.recolour.lightness_weight = num(r, "lightness_weight", w);
  s.recolour.min_alpha = num(r, "min_alpha", w);
  s.recolour.shading_radius_px = int(num(r, "shading_radius_px", w));
  s.recolour.shading_eps = num(r, "shading_eps", w);
  s.recolour.skin_min_l = r.at("skin_l").at(0), s.recolour.skin_max_l = r.at("skin_l").at(1);
  s.recolour.skin_min_chroma = r.at("skin_chroma").at(0), s.recolour.skin_max_chroma = r.at("skin_chroma").at(1);
  s.recolour.skin_min_hue_deg = r.at("skin_hue_deg").at(0), s.recolour.skin_max_hue_deg = r.at("skin_hue_deg").at(1);
  s.validate(w);
  return s;
}

void DrawOptions::validate(const std::string& where) const {
  auto range = [&](const char* name, double lo, double hi, double min_lo, double max_hi) {
    if (!(lo >= min_lo && lo <= hi && hi <= max_hi))
      throw_input_error(where, "{} range must satisfy {} <= min <= max <= {}, got [{}, {}]", name, min_lo, max_hi, lo, hi);
  };
  range("gamma", gamma_min, gamma_max, 0.05, 20);
  range("scale", scale_min, scale_max, 0.1, 10);
  range("saturation", saturation_min, saturation_max, 0, 1);
  range("brightness", brightness_min, brightness_max, 0.05, 20);
  range("texture_keep", texture_keep_min, texture_keep_max, 0, 1);
  range("background_gain", background_gain_min, background_gain_max, 0.01, 10);
  if (!(mirror_probability >= 0 && mirror_probability <= 1 && recolour_probability >= 0 &&
        recolour_probability <= 1))
    throw_input_error(where, "probabilities must be in [0, 1]");
  if (!(background_scale_max >= 1 && background_scale_max <= 10))
    throw_input_error(where, "background_scale_max must be in [1, 10], got {}", background_scale_max);
  if (!(background_tint >= 0 && background_tint < 1))
    throw_input_error(where, "background_tint must be in [0, 1), got {}", background_tint);
}

json DrawOptions::to_json() const {
  return {{"gamma", {gamma_min, gamma_max}},
          {"scale", {scale_min, scale_max}},
          {"mirror_probability", mirror_probability},
          {"recolour_probability", recolour_probability},
          {"saturation", {saturation_min, saturation_max}},
          {"brightness", {brightness_min, brightness_max}},
          {"texture_keep", {texture_keep_min, texture_keep_max}},
          {"background_scale_max", background_scale_max},
          {"background_gain", {background_gain_min, background_gain_max}},
          {"background_tint", background_tint}};
}

// --- parameters ----------------------------------------------------------------

json SampleParams::to_json() const {
  json rec = json::array();
  for (int id = 1; id < kMaxGarments; ++id) {
    const GarmentRecolour& r = recolour[id];
    rec.push_back({{"garment", id},
                   {"enabled", r.enabled},
                   {"hue_deg", r.hue_deg},
                   {"saturation", r.saturation},
                   {"brightness", r.brightness},
                   {"texture_keep", r.texture_keep}});
  }
  return {{"job_seed", job_seed},
          {"sample_key", sample_key},
          {"rng_seed", fmt::format("{:016x}", rng_seed)},
          {"background", background.to_json()},
          {"placement",
           {{"angle_rad", placement.angle_rad},
            {"scale", placement.scale},
            {"offset_px", {placement.offset_x_px, placement.offset_y_px}},
            {"mirror", placement.mirror},
            {"gain", placement.gain},
            {"tint_bgr", placement.tint_bgr}}},
          {"recolour", rec},
          {"gamma", gamma},
          {"geometry", {{"scale", geometry.scale}, {"mirror", geometry.mirror}}}};
}

SampleParams SampleParams::from_json(const json& j, const std::string& where) {
  SampleParams p;
  if (!j.is_object()) throw_input_error(where, "sample parameters must be a JSON object");
  if (!j.contains("job_seed") || !j["job_seed"].is_number_unsigned())
    throw_input_error(where, "field 'job_seed' missing or not an unsigned integer");
  p.job_seed = j["job_seed"].get<uint64_t>();
  if (!j.contains("sample_key") || !j["sample_key"].is_string())
    throw_input_error(where, "field 'sample_key' missing or not a string");
  p.sample_key = j["sample_key"];
  if (j.contains("rng_seed") && j["rng_seed"].is_string())
    p.rng_seed = std::stoull(j["rng_seed"].get<std::string>(), nullptr, 16);
  if (!j.contains("background")) throw_input_error(where, "field 'background' missing");
  p.background = BackgroundRef::from_json(j["background"], where);
  if (!j.contains("placement") || !j["placement"].is_object()) throw_input_error(where, "field 'placement' missing");
  const json& pl = j["placement"];
  const std::string wpl = where + ": placement";
  p.placement.angle_rad = num(pl, "angle_rad", wpl);
  p.placement.scale = num(pl, "scale", wpl);
  p.placement.offset_x_px = pl.at("offset_px").at(0).get<double>();
  p.placement.offset_y_px = pl.at("offset_px").at(1).get<double>();
  p.placement.mirror = flag(pl, "mirror", wpl);
  p.placement.gain = num(pl, "gain", wpl);
  for (int c = 0; c < 3; ++c) p.placement.tint_bgr[c] = pl.at("tint_bgr").at(c).get<double>();
  if (!j.contains("recolour") || !j["recolour"].is_array()) throw_input_error(where, "field 'recolour' missing");
  for (const json& r : j["recolour"]) {
    const std::string wr = where + ": recolour";
    const int id = int(num(r, "garment", wr));
    if (id < 1 || id >= kMaxGarments) throw_input_error(wr, "garment must be in [1, {}], got {}", kMaxGarments - 1, id);
    GarmentRecolour& g = p.recolour[id];
    g.enabled = flag(r, "enabled", wr);
    g.hue_deg = num(r, "hue_deg", wr);
    g.saturation = num(r, "saturation", wr);
    g.brightness = num(r, "brightness", wr);
    g.texture_keep = num(r, "texture_keep", wr);
  }
  p.gamma = num(j, "gamma", where);
  if (!(p.gamma > 0)) throw_input_error(where, "gamma must be > 0, got {}", p.gamma);
  if (!j.contains("geometry")) throw_input_error(where, "field 'geometry' missing");
  p.geometry.scale = num(j["geometry"], "scale", where + ": geometry");
  p.geometry.mirror = flag(j["geometry"], "mirror", where + ": geometry");
  if (!(p.geometry.scale > 0)) throw_input_error(where, "geometry.scale must be > 0, got {}", p.geometry.scale);
  return p;
}

json SampleDocument::to_json() const {
  json j = params.to_json();
  j["format"] = "egocap-augment-sample";
  j["version"] = 1;
  j["settings"] = settings.to_json();
  json src = {{"image", source.image}, {"flip", source.flip}};
  if (source.flip_after_prepare) src["flip_after_prepare"] = true;
  if (!source.garment_mask.empty()) {
    src["garment_mask"] = source.garment_mask;
    src["skin_ids"] = source.skin_ids;
  }
  for (const auto& [k, v] : source.context.items()) src[k] = v;
  j["source"] = src;
  j["output_format"] = output_format;
  return j;
}

SampleDocument SampleDocument::from_json(const json& j, const std::string& where) {
  validate_json(j, "augment-params", where);
  SampleDocument d;
  d.params = SampleParams::from_json(j, where);
  d.settings = AugmentSettings::from_json(j["settings"], where);
  const json& s = j["source"];
  d.source.image = s["image"];
  d.source.flip = s["flip"];
  d.source.flip_after_prepare = s.value("flip_after_prepare", false);  // absent before session 25
  d.source.garment_mask = s.value("garment_mask", std::string());
  if (s.contains("skin_ids")) d.source.skin_ids = s["skin_ids"].get<std::vector<int>>();
  d.source.context = json::object();
  for (const char* k : {"session", "sequence", "frame_index", "camera", "image_camera"})
    if (s.contains(k)) d.source.context[k] = s[k];
  d.output_format = j.value("output_format", std::string("png"));
  return d;
}

SampleParams draw_sample_params(uint64_t job_seed, const std::string& sample_key, const DrawOptions& d,
                                const BackgroundLibrary& library, cv::Size output) {
  if (library.size() == 0) throw_input_error("backgrounds", "the background library is empty");
  SampleParams p;
  p.job_seed = job_seed;
  p.sample_key = sample_key;
  p.rng_seed = sample_seed(job_seed, fnv1a64(sample_key));
  SampleRng rng(p.rng_seed);
  // Fixed draw order (changing it changes every sample: bump the params version).
  const size_t bg = rng.below(library.size());
  p.background = library.ref(bg);
  BackgroundPlacement& pl = p.placement;
  pl.angle_rad = rng.uniform(0, 2 * 3.14159265358979323846);
  pl.scale = rng.uniform(1.0, d.background_scale_max);
  const double reach =
      std::max(0.0, 0.5 * (library.canvas_side_px() - 1) * pl.scale - 0.5 * std::hypot(output.width, output.height) - 1);
  const double r = reach * std::sqrt(rng.uniform()), phi = rng.uniform(0, 2 * 3.14159265358979323846);
  pl.offset_x_px = r * std::cos(phi);
  pl.offset_y_px = r * std::sin(phi);
  pl.mirror = rng.bernoulli(0.5);
  pl.gain = rng.uniform(d.background_gain_min, d.background_gain_max);
  for (double& t : pl.tint_bgr) t = rng.uniform(1 - d.background_tint, 1 + d.background_tint);
  for (int id = 1; id < kMaxGarments; ++id) {
    GarmentRecolour& g = p.recolour[id];
    g.enabled = rng.bernoulli(d.recolour_probability);
    g.hue_deg = rng.uniform(0, 360);
    g.saturation = rng.uniform(d.saturation_min, d.saturation_max);
    g.brightness = rng.log_uniform(d.brightness_min, d.brightness_max);
    g.texture_keep = rng.uniform(d.texture_keep_min, d.texture_keep_max);
  }
  p.gamma = rng.log_uniform(d.gamma_min, d.gamma_max);
  p.geometry.scale = rng.uniform(d.scale_min, d.scale_max);
  p.geometry.mirror = rng.bernoulli(d.mirror_probability);
  return p;
}

// --- rendering -------------------------------------------------------------------

namespace {

// Per row, for the compositing loop: the image circle's span and the span of
// every pixel with α > 0.
void find_row_spans(PreparedFrame& f) {
  const int H = f.resized.rows, W = f.resized.cols;
  f.circle_rows.assign(H, RowSpan{});
  f.foreground_rows.assign(H, RowSpan{});
  for (int y = 0; y < H; ++y) {
    const uchar* c = f.matte.circle_mask.ptr<uchar>(y);
    const float* a = f.matte.alpha.ptr<float>(y);
    int x0 = 0, x1 = W;
    while (x0 < W && !c[x0]) ++x0;
    while (x1 > x0 && !c[x1 - 1]) --x1;
    f.circle_rows[y] = {x0, x1};
    int f0 = 0, f1 = W;
    while (f0 < W && !(a[f0] > 0.f)) ++f0;
    while (f1 > f0 && !(a[f1 - 1] > 0.f)) --f1;
    f.foreground_rows[y] = {f0, f1};
  }
}

}  // namespace

void prepare_frame(const SourceFrame& src, const AugmentSettings& s, PreparedFrame& f, const std::string& where) {
  if (src.image.empty() || src.image.type() != CV_8UC3)
    throw_input_error(where, "expected a non-empty 8-bit BGR image, got type {} ({}x{})", src.image.type(),
                      src.image.cols, src.image.rows);
  if (src.flip_source && src.flip_after_prepare) {
    // The image as it is (a given circle and the garment mask as they are in
    // it), then the prepared frame mirrored.
    SourceFrame as_is = src;
    as_is.flip_source = as_is.flip_after_prepare = false;
    AugmentSettings unmirrored = s;
    if (unmirrored.key.circle) unmirrored.key.circle->cx_px = (src.image.cols - 1) - unmirrored.key.circle->cx_px;
    thread_local PreparedFrame scratch;
    prepare_frame(as_is, unmirrored, scratch, where);
    mirror_prepared_frame(scratch, src.labels, f);
    return;
  }
  const cv::Mat* img = &src.image;
  cv::Mat flipped;
  if (src.flip_source) {
    cv::flip(src.image, flipped, 1);
    img = &flipped;
  }
  if (img->size() == s.output)
    img->copyTo(f.resized);
  else
    cv::resize(*img, f.resized, s.output, 0, 0, cv::INTER_AREA);
  const cv::Matx23d to_out = resize_transform(img->size(), s.output);
  KeyOptions key = s.key;
  if (key.circle) {  // given in source pixels (of the flipped image when flipped)
    const ImageCircle c = *key.circle;
    key.circle = ImageCircle{to_out(0, 0) * c.cx_px + to_out(0, 2), to_out(1, 1) * c.cy_px + to_out(1, 2),
                             c.radius_px * std::min(to_out(0, 0), to_out(1, 1))};
  }
  compute_matte(f.resized, key, f.matte, where);
  extract_foreground(f.resized, f.matte, key, f.foreground);
  cv::Mat mask;
  if (!src.garment_mask.empty()) {
    cv::Mat m = src.garment_mask;
    if (src.flip_source) cv::flip(src.garment_mask, m, 1);
    cv::resize(m, mask, s.output, 0, 0, cv::INTER_NEAREST);
  }
  decompose_foreground(f.foreground, f.matte.alpha, s.recolour, f.intrinsic, mask, src.skin_ids);
  f.source_size = img->size();
  f.labels = transform_keypoints(src.labels, to_out, false, s.output);
  find_row_spans(f);
}

void mirror_prepared_frame(const PreparedFrame& in, const Keypoints& labels, PreparedFrame& out) {
  CV_Assert(&in != &out);
  const int W = in.resized.cols;
  cv::flip(in.resized, out.resized, 1);
  const Matte& m = in.matte;
  Matte& mo = out.matte;
  cv::flip(m.alpha, mo.alpha, 1);
  if (!m.plate.empty()) cv::flip(m.plate, mo.plate, 1);
  cv::flip(m.circle_mask, mo.circle_mask, 1);
  mo.circle = m.circle;
  mo.circle.cx_px = (W - 1) - m.circle.cx_px;
  mo.fg_box = m.fg_box.empty() ? m.fg_box : cv::Rect(W - m.fg_box.x - m.fg_box.width, m.fg_box.y, m.fg_box.width,
                                                     m.fg_box.height);
  mo.circle_rows.resize(m.circle_rows.size());
  for (size_t y = 0; y < m.circle_rows.size(); ++y) {
    const cv::Vec2i r = m.circle_rows[y];
    mo.circle_rows[y] = r[0] < r[1] ? cv::Vec2i(W - r[1], W - r[0]) : r;
  }
  cv::flip(in.foreground, out.foreground, 1);
  const IntrinsicFrame& i = in.intrinsic;
  IntrinsicFrame& io = out.intrinsic;
  cv::flip(i.shading, io.shading, 1);
  cv::flip(i.log_rel, io.log_rel, 1);
  cv::flip(i.garment, io.garment, 1);
  io.garments = i.garments;
  out.source_size = in.source_size;
  out.labels = transform_keypoints(labels, resize_transform(in.source_size, in.resized.size()), false,
                                   in.resized.size());
  find_row_spans(out);
}

void render_sample(const PreparedFrame& f, const SampleParams& p, const cv::Mat& canvas, const AugmentSettings& s,
                   RenderBuffers& b, cv::Mat& out, Keypoints& labels) {
  const cv::Size size = f.resized.size();
  const int W = size.width, H = size.height;
  CV_Assert(canvas.type() == CV_8UC3 && canvas.cols == canvas.rows);
  CV_Assert(static_cast<int>(f.circle_rows.size()) == H && static_cast<int>(f.foreground_rows.size()) == H);
  // Background: one warp of the cached canvas, then per channel v → gamma(sat(gain·tint_c·v)).
  // Only the image circle's bounding box is warped (outside the circle the
  // sample is black): the transform shifted to the box's corner.
  int bx0 = W, bx1 = 0, by0 = H, by1 = 0;
  for (int y = 0; y < H; ++y) {
    const RowSpan cs = f.circle_rows[y];
    if (cs.x0 >= cs.x1) continue;
    bx0 = std::min(bx0, cs.x0), bx1 = std::max(bx1, cs.x1), by0 = std::min(by0, y), by1 = y + 1;
  }
  b.background.create(size, CV_8UC3);
  if (bx0 < bx1) {
    bx0 = std::max(bx0, 0), bx1 = std::min(bx1, W);
    cv::Matx23d M = background_transform(canvas.cols, p.placement, size);
    M(0, 2) -= bx0, M(1, 2) -= by0;
    cv::Mat roi = b.background(cv::Rect(bx0, by0, bx1 - bx0, by1 - by0));
    cv::warpAffine(canvas, roi, M, roi.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
  }
  const std::array<uchar, 256> gamma = gamma_table(p.gamma);
  uchar tint[3][256], lut[3][256];  // lut = gamma ∘ tint, per channel
  for (int c = 0; c < 3; ++c) {
    const double g = p.placement.gain * p.placement.tint_bgr[c];
    for (int v = 0; v < 256; ++v) {
      tint[c][v] = cv::saturate_cast<uchar>(g * v);
      lut[c][v] = gamma[tint[c][v]];
    }
  }
  b.composite.create(size, CV_8UC3);
  // Foreground spans: recolour (recolour.h) and blend over the tinted background.
  RecolourTargets targets;
  recolour_targets(f.intrinsic, p.recolour, targets);
  const float amin = float(s.recolour.min_alpha);
  for (int y = 0; y < H; ++y) {
    uchar* q = b.composite.ptr<uchar>(y);
    const uchar* bg = b.background.ptr<uchar>(y);
    // outside the circle: black (through the gamma table); inside: the tinted background
    const RowSpan cs = f.circle_rows[y];
    const int c0 = std::clamp(cs.x0, 0, W), c1 = std::clamp(cs.x1, c0, W);
    std::fill(q, q + 3 * c0, gamma[0]);
    std::fill(q + 3 * c1, q + 3 * W, gamma[0]);
    auto background_only = [&](int x) {
      q[3 * x] = lut[0][bg[3 * x]];
      q[3 * x + 1] = lut[1][bg[3 * x + 1]];
      q[3 * x + 2] = lut[2][bg[3 * x + 2]];
    };
    // the table alone on the circle's span outside the foreground's span; in
    // it, on the pixels with α = 0 (the blend below writes the others)
    const RowSpan fs = f.foreground_rows[y];
    const int f0 = fs.x0 < fs.x1 ? std::clamp(fs.x0, c0, c1) : c1, f1 = fs.x0 < fs.x1 ? std::clamp(fs.x1, f0, c1) : c1;
    for (int x = c0; x < f0; ++x) background_only(x);
    for (int x = f1; x < c1; ++x) background_only(x);
    if (fs.x0 >= fs.x1) continue;
    const float* fg = f.foreground.ptr<float>(y);
    const float* a = f.matte.alpha.ptr<float>(y);
    const uchar* g = f.intrinsic.garment.ptr<uchar>(y);
    const float* sh = f.intrinsic.shading.ptr<float>(y);
    const float* lr = f.intrinsic.log_rel.ptr<float>(y);
    for (int x = fs.x0; x < fs.x1; ++x) {
      const float al = a[x];
      if (!(al > 0.f)) {  // (α is 0 outside the circle)
        if (x >= f0 && x < f1) background_only(x);
        continue;
      }
      float F[3] = {fg[3 * x], fg[3 * x + 1], fg[3 * x + 2]};
      const RecolourTarget& tg = targets[g[x]];
      if (tg.on && al >= amin) {
        const float v = al * tg.scale * sh[x] * std::exp(tg.beta * lr[x]);
        for (int k = 0; k < 3; ++k) F[k] = std::min(255.f * al, v * tg.c[k]);
      }
      const float w = 1.f - al;
      for (int k = 0; k < 3; ++k) {
        const int v = static_cast<int>(F[k] + w * tint[k][bg[3 * x + k]] + 0.5f);
        q[3 * x + k] = gamma[v > 255 ? 255 : (v < 0 ? 0 : v)];
      }
    }
  }
  // black outside the image circle and the foreground's spans (gamma keeps 0 at 0)
  b.nonzero_rows.resize(H);
  for (int y = 0; y < H; ++y) {
    const RowSpan c = f.circle_rows[y], g = f.foreground_rows[y];
    b.nonzero_rows[y] = c.x0 >= c.x1 ? g : (g.x0 >= g.x1 ? c : RowSpan{std::min(c.x0, g.x0), std::max(c.x1, g.x1)});
  }
  static const std::vector<RowSpan> kNoSpans;  // a gamma that lifts black: every pixel computed
  apply_jitter(b.composite, p.geometry, out, gamma[0] == 0 ? b.nonzero_rows : kNoSpans);  // no copy per sample
  labels = transform_keypoints(f.labels, jitter_transform(size, p.geometry), p.geometry.mirror, size);
}

}  // namespace egocap::augment
