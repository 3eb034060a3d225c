// Samples are reproducible: the same (job seed, sample key) draws the same
// parameters, and the same parameters render the same bytes — also after a
// JSON round trip through the stored document (validated by the schema).
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <set>

#include <opencv2/imgproc.hpp>

#include "augment/render.h"
#include "core/random.h"
#include "core/error.h"
#include "testing/green_screen_frame.h"

namespace egocap::augment {
namespace {

SourceFrame source_from(const testing::SyntheticFrame& f) {
  SourceFrame s;
  s.image = f.image;
  s.labels[0] = {305, 105, Visibility::kVisible};                                      // head
  s.labels[static_cast<int>(Label::kLeftWrist)] = {190, 260, Visibility::kVisible};
  s.labels[static_cast<int>(Label::kRightWrist)] = {430, 270, Visibility::kOccluded};
  return s;
}

TEST(Render, SameParametersSameBytes) {
  const auto f = testing::render_synthetic_frame();
  const AugmentSettings settings;
  PreparedFrame a, b;
  prepare_frame(source_from(f), settings, a);
  prepare_frame(source_from(f), settings, b);  // a second, independent preparation
  const int side = canvas_side_for(640, 512);
  const BackgroundLibrary lib = BackgroundLibrary::procedural(1, 7, side);
  RenderBuffers buf1, buf2;
  for (const char* key : {"s/seq/0/cam/0/0", "s/seq/0/cam/0/1", "s/seq/0/cam/0/2"}) {
    const SampleParams p = draw_sample_params(42, key, DrawOptions{}, lib, settings.output);
    cv::Mat out1, out2, out3;
    Keypoints k1, k2, k3;
    const cv::Mat& bg = lib.canvas(lib.index_of(p.background));
    render_sample(a, p, bg, settings, buf1, out1, k1);
    render_sample(b, p, bg, settings, buf2, out2, k2);
    render_sample(a, p, bg, settings, buf1, out3, k3);  // reused buffers
    ASSERT_EQ(out1.size(), cv::Size(640, 512));
    EXPECT_EQ(cv::norm(out1, out2, cv::NORM_INF), 0.0) << key;
    EXPECT_EQ(cv::norm(out1, out3, cv::NORM_INF), 0.0) << key;
    for (int i = 0; i < kNumLabels; ++i) EXPECT_EQ(k1[i].x_px, k2[i].x_px);

    // Through the stored document (schema-validated) and back.
    SampleDocument doc;
    doc.params = p;
    doc.settings = settings;
    doc.source.image = "frame.png";
    const SampleDocument back = SampleDocument::from_json(nlohmann::json::parse(doc.to_json().dump()), "row");
    EXPECT_EQ(back.to_json(), doc.to_json());
    EXPECT_EQ(back.settings.key.unmix_min_sin2, settings.key.unmix_min_sin2);
    EXPECT_EQ(back.settings.key.unmix_snap, settings.key.unmix_snap);
    // A document from before the band's plane fit (session 6) has neither
    // field; its sample was keyed by the colour-difference unmixing alone,
    // which unmix_min_sin2 = 1 selects (matte.h), so it re-renders as stored.
    nlohmann::json before_plane_fit = doc.to_json();
    before_plane_fit["settings"]["key"].erase("unmix_snap");
    before_plane_fit["settings"]["key"].erase("unmix_min_sin2");
    EXPECT_EQ(SampleDocument::from_json(before_plane_fit, "row").settings.key.unmix_min_sin2, 1.0);
    const cv::Mat canvas = load_background(back.params.background, side);
    EXPECT_EQ(cv::norm(canvas, bg, cv::NORM_INF), 0.0) << "procedural background not reproduced";
    PreparedFrame c;
    prepare_frame(source_from(f), back.settings, c);
    RenderBuffers buf3;
    render_sample(c, back.params, canvas, back.settings, buf3, out2, k2);
    EXPECT_EQ(cv::norm(out1, out2, cv::NORM_INF), 0.0) << key;
  }
}

TEST(Render, DrawsDependOnSeedAndKeyOnly) {
  const BackgroundLibrary lib = BackgroundLibrary::procedural(2, 1, 64);
  const DrawOptions d;
  const auto p1 = draw_sample_params(5, "k", d, lib, {640, 512}).to_json();
  const auto p2 = draw_sample_params(5, "k", d, lib, {640, 512}).to_json();
  const auto p3 = draw_sample_params(6, "k", d, lib, {640, 512}).to_json();
  const auto p4 = draw_sample_params(5, "k2", d, lib, {640, 512}).to_json();
  EXPECT_EQ(p1, p2);
  EXPECT_NE(p1, p3);
  EXPECT_NE(p1, p4);
  // Ranges of the paper over many draws: γ ∈ [0.5, 2] log-uniform, scale ±15 %.
  double log_gamma_sum = 0;
  int mirrors = 0;
  std::set<size_t> kinds;
  const int n = 2000;
  for (int i = 0; i < n; ++i) {
    const SampleParams p = draw_sample_params(9, std::to_string(i), d, lib, {640, 512});
    ASSERT_GE(p.gamma, 0.5);
    ASSERT_LE(p.gamma, 2.0);
    ASSERT_GE(p.geometry.scale, 0.85);
    ASSERT_LE(p.geometry.scale, 1.15);
    log_gamma_sum += std::log(p.gamma);
    mirrors += p.geometry.mirror;
    kinds.insert(static_cast<size_t>(p.background.kind));
  }
  EXPECT_NEAR(log_gamma_sum / n, 0.0, 0.03);  // E[log γ] = 0, sd(log γ)/√n ≈ 0.009
  EXPECT_NEAR(mirrors / double(n), 0.5, 0.05);
  EXPECT_EQ(kinds.size(), 5u);
}

TEST(Render, OutsideTheCircleStaysBlackAndLabelsFollow) {
  const auto f = testing::render_synthetic_frame();
  AugmentSettings settings;
  PreparedFrame pf;
  prepare_frame(source_from(f), settings, pf);
  const BackgroundLibrary lib = BackgroundLibrary::procedural(1, 3, canvas_side_for(640, 512));
  SampleParams p = draw_sample_params(1, "x", DrawOptions{}, lib, settings.output);
  p.geometry = {1.0, true};
  p.gamma = 1.0;
  RenderBuffers buf;
  cv::Mat out;
  Keypoints k;
  render_sample(pf, p, lib.canvas(lib.index_of(p.background)), settings, buf, out, k);
  EXPECT_EQ(out.at<cv::Vec3b>(0, 0), cv::Vec3b(0, 0, 0));
  EXPECT_EQ(out.at<cv::Vec3b>(511, 639), cv::Vec3b(0, 0, 0));
  // mirrored: the subject's left wrist label is now the right wrist at 639 − x
  EXPECT_DOUBLE_EQ(k[static_cast<int>(Label::kRightWrist)].x_px, 639.0 - 190.0);
  EXPECT_EQ(k[static_cast<int>(Label::kLeftWrist)].visibility, Visibility::kOccluded);
  // the foreground is there: the head pixel (mirrored) is skin-coloured, not key-coloured
  const cv::Vec3b head = out.at<cv::Vec3b>(105, 639 - 305);
  EXPECT_LE(head[1], std::max(head[0], head[2]));
}

// The fused per-sample pass (render.h) is the plain pipeline, pixel for pixel:
// recolour_foreground (whose shading/skin guarantees recolour_test.cpp checks)
// → composite over the placed, tinted background inside the circle → gamma
// table → jitter. So the recolouring must-shows hold for the batch's output.
TEST(Render, FusedPassEqualsThePlainPipeline) {
  const auto f = testing::render_synthetic_frame();
  const AugmentSettings settings;
  PreparedFrame pf;
  prepare_frame(source_from(f), settings, pf);
  const BackgroundLibrary lib = BackgroundLibrary::procedural(1, 11, canvas_side_for(640, 512));
  RenderBuffers buf;
  int recoloured_samples = 0;
  // sample 4: a canvas smaller than the output's diagonal, so that the
  // background warp needs its border rule (BORDER_REFLECT) too
  cv::Mat small;
  cv::resize(lib.canvas(0), small, {501, 501}, 0, 0, cv::INTER_AREA);
  for (int i = 0; i < 5; ++i) {
    SampleParams p = draw_sample_params(5, "fused/" + std::to_string(i), DrawOptions{}, lib, settings.output);
    if (i == 0) p.geometry = {1.0, false};  // the exact-copy path of apply_jitter too
    const cv::Mat& canvas = i == 4 ? small : lib.canvas(lib.index_of(p.background));
    cv::Mat out;
    Keypoints k;
    render_sample(pf, p, canvas, settings, buf, out, k);

    // the plain pipeline, written out
    // the background warped on the image circle's bounding box (outside it the
    // sample is black), as render_sample does: the same fixed-point
    // coordinates as a full-frame warp up to rounding of the shifted
    // translation (checked against it below within 3 levels)
    const cv::Rect box = cv::boundingRect(pf.matte.circle_mask);
    cv::Matx23d M = background_transform(canvas.cols, p.placement, {640, 512});
    cv::Mat bg(512, 640, CV_8UC3, cv::Scalar::all(0)), full;
    cv::warpAffine(canvas, full, M, {640, 512}, cv::INTER_LINEAR, cv::BORDER_REFLECT);
    M(0, 2) -= box.x, M(1, 2) -= box.y;
    cv::Mat bg_box = bg(box);
    cv::warpAffine(canvas, bg_box, M, box.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
    EXPECT_LE(cv::norm(bg(box), full(box), cv::NORM_INF), 3.0);
    for (int y = 0; y < 512; ++y)
      for (int x = 0; x < 640; ++x)
        for (int c = 0; c < 3; ++c) {
          uchar& v = bg.at<cv::Vec3b>(y, x)[c];
          v = cv::saturate_cast<uchar>(p.placement.gain * p.placement.tint_bgr[c] * v);
        }
    cv::Mat rec;
    recolour_foreground(pf.foreground, pf.matte.alpha, pf.intrinsic, p.recolour, settings.recolour, rec);
    recoloured_samples += cv::norm(rec, pf.foreground, cv::NORM_INF) > 0;
    const std::array<uchar, 256> lut = gamma_table(p.gamma);
    cv::Mat comp(512, 640, CV_8UC3);
    for (int y = 0; y < 512; ++y)
      for (int x = 0; x < 640; ++x) {
        cv::Vec3b& q = comp.at<cv::Vec3b>(y, x);
        if (!pf.matte.circle_mask.at<uchar>(y, x)) {
          q = cv::Vec3b(lut[0], lut[0], lut[0]);
          continue;
        }
        const float a = pf.matte.alpha.at<float>(y, x);
        const cv::Vec3f F = rec.at<cv::Vec3f>(y, x);
        for (int c = 0; c < 3; ++c) {
          const int v = static_cast<int>(F[c] + (1.f - a) * bg.at<cv::Vec3b>(y, x)[c] + 0.5f);
          q[c] = lut[std::clamp(v, 0, 255)];
        }
      }
    cv::Mat want;
    apply_jitter(comp, p.geometry, want);
    EXPECT_EQ(cv::norm(out, want, cv::NORM_INF), 0.0) << "sample " << i;
  }
  EXPECT_GT(recoloured_samples, 0);  // the comparison covered recoloured garments
}

TEST(Render, StoredDocumentErrorsNameTheField) {
  nlohmann::json j = {{"format", "egocap-augment-sample"}, {"version", 1}};
  try {
    SampleDocument::from_json(j, "samples row 7");
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("samples row 7"), std::string::npos) << e.what();
  }
  EXPECT_THROW(BackgroundRef::from_json({{"source", "procedural"}, {"kind", "marble"}, {"seed", 1}}, "row"),
               InputError);
}

TEST(Render, RngIsStable) {
  // Pinned values: if these change, every stored sample changes.
  EXPECT_EQ(splitmix64(0), 0xe220a8397b1dcdafull);
  SampleRng r(sample_seed(1, fnv1a64("a")));
  const double u = r.uniform();
  EXPECT_GE(u, 0.0);
  EXPECT_LT(u, 1.0);
  SampleRng r2(sample_seed(1, fnv1a64("a")));
  EXPECT_EQ(r2.uniform(), u);
}

TEST(Render, MirroringThePreparedFrameMatchesPreparingTheMirroredImage) {
  // A mirrored view is keyed and decomposed as its image is, then the
  // prepared frame mirrored (mirror_prepared_frame). Against preparing the
  // mirrored image itself (documents before session 25), every map must
  // agree up to the keying's and k-means' last bits, the garments up to
  // their numbering. Measured on this frame (session 25): α mean |Δ| 9.4e-10,
  // the foreground 9.1e-8 grey levels, the shading 2.3e-7, 2 of 47 797
  // garment pixels (0.004 %) in another (matched) garment; the bounds are
  // ~100× those (12× for the garments): a map left unmirrored is off by
  // whole grey levels.
  const auto f = testing::render_synthetic_frame({1280, 1024}, 5, 12, 30, 2);
  const AugmentSettings settings;
  SourceFrame mirrored_first;
  cv::flip(f.image, mirrored_first.image, 1);
  mirrored_first.flip_source = false;  // the image as a mirrored view sees it, prepared as it is
  mirrored_first.labels[0] = {1279.0 - 610, 210, Visibility::kVisible};
  mirrored_first.labels[static_cast<int>(Label::kLeftWrist)] = {1279.0 - 380, 520, Visibility::kOccluded};
  PreparedFrame want;
  prepare_frame(mirrored_first, settings, want);

  SourceFrame view;  // the same view as stored: the unmirrored image, flagged
  view.image = f.image;
  view.flip_source = view.flip_after_prepare = true;
  view.labels = mirrored_first.labels;  // a mirrored view's labels refer to the mirrored image
  PreparedFrame got;
  prepare_frame(view, settings, got);

  ASSERT_EQ(got.resized.size(), want.resized.size());
  EXPECT_EQ(got.source_size, cv::Size(1280, 1024));
  EXPECT_LE(cv::norm(got.resized, want.resized, cv::NORM_INF), 1.0);  // INTER_AREA's rounding, mirrored
  for (int i = 0; i < kNumLabels; ++i) {
    EXPECT_EQ(got.labels[i].visibility, want.labels[i].visibility);
    EXPECT_DOUBLE_EQ(got.labels[i].x_px, want.labels[i].x_px);
    EXPECT_DOUBLE_EQ(got.labels[i].y_px, want.labels[i].y_px);
  }
  EXPECT_NEAR(got.matte.circle.cx_px, want.matte.circle.cx_px, 0.5);
  EXPECT_NEAR(got.matte.circle.radius_px, want.matte.circle.radius_px, 0.5);
  const double alpha_diff = cv::norm(got.matte.alpha, want.matte.alpha, cv::NORM_L1) / double(got.matte.alpha.total());
  cv::Mat fg_diff;
  cv::absdiff(got.foreground, want.foreground, fg_diff);
  const double foreground_diff = cv::mean(fg_diff.reshape(1))[0];
  const double shading_diff =
      cv::norm(got.intrinsic.shading, want.intrinsic.shading, cv::NORM_L1) / double(got.intrinsic.shading.total());
  // garments: the best one-to-one match of the two numberings, greedily by overlap
  std::map<std::pair<int, int>, int> overlap;
  int garment_pixels = 0;
  for (int y = 0; y < got.intrinsic.garment.rows; ++y)
    for (int x = 0; x < got.intrinsic.garment.cols; ++x) {
      const int a = got.intrinsic.garment.at<uchar>(y, x), b = want.intrinsic.garment.at<uchar>(y, x);
      if (a || b) ++overlap[{a, b}], ++garment_pixels;
    }
  std::vector<std::pair<int, std::pair<int, int>>> by_size;
  for (const auto& [ab, n] : overlap) by_size.push_back({n, ab});
  std::sort(by_size.rbegin(), by_size.rend());
  std::set<int> used_a, used_b;
  int matched = 0;
  for (const auto& [n, ab] : by_size)
    if (!used_a.count(ab.first) && !used_b.count(ab.second)) used_a.insert(ab.first), used_b.insert(ab.second), matched += n;
  const double garment_mismatch = 1.0 - double(matched) / std::max(1, garment_pixels);
  std::printf("mirrored after preparing vs before: alpha mean |d| %.2e, foreground %.2e grey levels, shading %.2e, "
              "garment pixels in another garment %.3f %% (of %d)\n",
              alpha_diff, foreground_diff, shading_diff, 100 * garment_mismatch, garment_pixels);
  EXPECT_GT(garment_pixels, 10000);
  EXPECT_LT(alpha_diff, 1e-7);
  EXPECT_LT(foreground_diff, 1e-5);
  EXPECT_LT(shading_diff, 3e-5);
  EXPECT_LT(garment_mismatch, 5e-4);
  // the compositing spans follow the mirrored maps exactly
  for (int y = 0; y < got.resized.rows; ++y) {
    const RowSpan c = got.circle_rows[y], g = got.foreground_rows[y];
    const uchar* cm = got.matte.circle_mask.ptr<uchar>(y);
    const float* al = got.matte.alpha.ptr<float>(y);
    for (int x = 0; x < got.resized.cols; ++x) {
      if (cm[x]) {
        ASSERT_TRUE(x >= c.x0 && x < c.x1) << y;
      }
      if (al[x] > 0.f) {
        ASSERT_TRUE(x >= g.x0 && x < g.x1) << y;
      }
    }
  }
}

TEST(Render, ProceduralFloorsAreTheBytesOfEarlierVersions) {
  // A stored sample names its floor by kind and seed only: re-rendering it
  // years later must give the same canvas. Pinned FNV-1a hashes of every
  // kind's canvas (two seeds each, the job's canvas side for 640x512),
  // taken from the build before session 25 replaced the per-pixel
  // cv::cvtColor HSV conversion by augment's own.
  const int side = canvas_side_for(640, 512);
  std::string got;
  for (const uint64_t seed : {uint64_t{3}, uint64_t{0x1f2e3d4c5b6a7ull}})
    for (int k = 0; k < static_cast<int>(kBackgroundKindNames.size()); ++k) {
      const cv::Mat c = render_procedural_background(static_cast<BackgroundKind>(k), seed, side);
      ASSERT_TRUE(c.isContinuous());
      const std::string_view bytes(reinterpret_cast<const char*>(c.data), c.total() * c.elemSize());
      got += fmt::format("{} {} {:016x}\n", kBackgroundKindNames[k], seed, fnv1a64(bytes));
    }
  const std::string want =
      "tiles 3 e12cbd4fe8550972\n"
      "wood 3 9ba8965aa6d9e050\n"
      "concrete 3 b9ea640d0d547fc4\n"
      "grass 3 76b2a65994fb0d22\n"
      "carpet 3 75f0a561b9db64f1\n"
      "tiles 548535317935783 d041fdc34ff50eae\n"
      "wood 548535317935783 1781bd8eee32b73e\n"
      "concrete 548535317935783 ee2a1338106d5bdb\n"
      "grass 548535317935783 dec8ca1b58304a62\n"
      "carpet 548535317935783 fe47f5c1e30b6d25\n";
  EXPECT_EQ(got, want);
}

}  // namespace
}  // namespace egocap::augment
