#include "tracker/render.h"

#include <cmath>
#include <cstring>
#include <random>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "core/error.h"
#include "tracker/body_model.h"
#include "testing/tracker_cameras.h"

namespace egocap::tracker {
namespace {

constexpr double kSqrt2Pi = 2.50662827463100050242;

PosedGaussian gaussian(const Vec3& centre, double sigma, double optical_depth = kCentralOpticalDepth,
                       const Vec3& colour = Vec3(0.2, 0.5, 0.8), Garment garment = Garment::kShirt) {
  return {centre, sigma, optical_depth / (sigma * kSqrt2Pi), colour, garment, 0};
}

/// Brute force of eq. PreciseGaussianVisibility: the 3-D density summed at
/// points along the ray (no 1-D reduction, no erf), τ by the cumulative
/// trapezoid rule, V_q by the trapezoid rule on T·G_q; `steps` uniform steps
/// on [0, s_max]. Both rules are second order: with steps of 1/1000 of the
/// smallest σ the relative error is ~1e-7.
struct Brute {
  std::vector<double> visibility;
  double alpha;
};
Brute brute_force(const std::vector<PosedGaussian>& gs, const Vec3& o, const Vec3& dir, double s_max, int steps) {
  const Vec3 n = dir.normalized();
  const double ds = s_max / steps;
  auto density = [&](double s, std::vector<double>& each) {
    const Vec3 x = o + s * n;
    double sum = 0.0;
    for (std::size_t q = 0; q < gs.size(); ++q) {
      const double r2 = (x - gs[q].centre_in_world).squaredNorm();
      each[q] = gs[q].density_per_m * std::exp(-r2 / (2.0 * gs[q].sigma_m * gs[q].sigma_m));
      sum += each[q];
    }
    return sum;
  };
  Brute out{std::vector<double>(gs.size(), 0.0), 0.0};
  std::vector<double> prev(gs.size()), cur(gs.size());
  double tau = 0.0;
  double rho_prev = density(0.0, prev);
  for (int k = 1; k <= steps; ++k) {
    const double rho = density(k * ds, cur);
    const double tau_next = tau + 0.5 * ds * (rho_prev + rho);
    const double t0 = std::exp(-tau), t1 = std::exp(-tau_next);
    for (std::size_t q = 0; q < gs.size(); ++q) out.visibility[q] += 0.5 * ds * (t0 * prev[q] + t1 * cur[q]);
    tau = tau_next;
    rho_prev = rho;
    std::swap(prev, cur);
  }
  out.alpha = 1.0 - std::exp(-tau);
  return out;
}

/// Relative tolerance on V_q (see VisibilityMatchesBruteForceIntegration).
constexpr double kVisibilityTolerance = 5e-4;

RenderOptions exact_options() {
  RenderOptions o;
  o.cull_sigmas = 10.0;      // no culling: compare the quadrature alone
  o.min_transmittance = 0.0;  // march to the end
  return o;
}

struct RayCase {
  const char* name;
  std::vector<PosedGaussian> gs;
  Vec3 origin, dir;
};

std::vector<RayCase> ray_cases() {
  std::vector<RayCase> cases;
  cases.push_back({"single_through_centre", {gaussian({0, 0, 1}, 0.03)}, Vec3::Zero(), Vec3(0, 0, 1)});
  cases.push_back({"single_grazing_2.5sigma", {gaussian({0.075, 0, 1}, 0.03)}, Vec3::Zero(), Vec3(0, 0, 1)});
  cases.push_back({"two_overlapping_equal",
                   {gaussian({0.01, 0, 1.0}, 0.03), gaussian({-0.01, 0.01, 1.04}, 0.03, 5.0, Vec3(0.9, 0.1, 0.1))},
                   Vec3::Zero(), Vec3(0, 0, 1)});
  cases.push_back({"small_opaque_inside_large",
                   {gaussian({0, 0, 1.0}, 0.06, 3.0), gaussian({0.005, 0, 0.99}, 0.01, 8.0, Vec3(1, 1, 0))},
                   Vec3::Zero(), Vec3(0, 0, 1)});
  cases.push_back({"translucent_chain",
                   {gaussian({0, 0, 0.5}, 0.02, 0.5), gaussian({0.01, 0, 0.55}, 0.025, 0.7),
                    gaussian({-0.01, 0.01, 0.6}, 0.015, 0.3), gaussian({0, 0, 0.9}, 0.05, 4.0)},
                   Vec3::Zero(), Vec3(0, 0, 1)});
  // A slanted ray from an offset origin through a limb of 6 Gaussians.
  std::vector<PosedGaussian> limb;
  for (int i = 0; i < 6; ++i) limb.push_back(gaussian(Vec3(0.3 + 0.04 * i, 0.2, 1.5 - 0.02 * i), 0.02 + 0.002 * i));
  cases.push_back({"limb_slanted", limb, Vec3(0.05, -0.02, 0.0), Vec3(0.39, 0.22, 1.42) - Vec3(0.05, -0.02, 0.0)});
  // The camera inside a Gaussian's support (s = 0 lies within 1σ of it).
  cases.push_back({"origin_inside", {gaussian({0, 0, 0.02}, 0.03, 2.0), gaussian({0, 0, 0.5}, 0.03)},
                   Vec3::Zero(), Vec3(0, 0, 1)});
  return cases;
}

// The visibility quadrature (composite 8-point Gauss–Legendre, panels of
// kPanelSigmas = 4σ over ±4σ, nodes in float) against the brute force on rays
// through overlapping Gaussians. Error sources: (1) the mass of a lone
// Gaussian beyond ±4σ, erfc(4/√2) = 6.3e-5 (more, ~1.6e-4, where T varies
// across the cut); (2) the quadrature error of the degree-15 rule on 4σ
// panels, worst 2.2e-4 relative on these rays (QuadratureRuleTable); (3) float
// nodes, ~1e-6. A relative error of 5e-4 on each V_q (plus 1e-6 absolute for
// tiny ones) leaves margin and is 0.13 of an 8-bit level on the colour; alpha
// is closed-form (double) and must agree to the brute force's own error (1e-6).
TEST(RenderRay, VisibilityMatchesBruteForceIntegration) {
  const RenderOptions opts = exact_options();
  for (const RayCase& c : ray_cases()) {
    const RayIntegral r = integrate_ray(c.gs, c.origin, c.dir, opts);
    double min_sigma = 1e9;
    for (const auto& g : c.gs) min_sigma = std::min(min_sigma, g.sigma_m);
    const Brute bf = brute_force(c.gs, c.origin, c.dir, 2.5, static_cast<int>(2.5 / (min_sigma / 1000.0)));
    EXPECT_NEAR(r.alpha, bf.alpha, 1e-6) << c.name;
    double sum = 0.0;
    for (std::size_t q = 0; q < c.gs.size(); ++q) {
      sum += r.visibility[q];
      EXPECT_NEAR(r.visibility[q], bf.visibility[q], kVisibilityTolerance * bf.visibility[q] + 1e-6) << c.name << " q=" << q;
    }
    // Σ_q V_q = 1 − T(∞): the fractions of light absorbed add up to alpha.
    EXPECT_NEAR(sum, r.alpha, kVisibilityTolerance * r.alpha + 1e-6) << c.name;
  }
}

// A coarser rule (3 nodes on 4σ panels) breaks the bound on the same rays:
// the rays are hard enough to tell rules apart.
TEST(RenderRay, CoarserQuadratureFailsTheBound) {
  RenderOptions coarse = exact_options();
  coarse.panel_sigmas = 4.0;
  coarse.quadrature_nodes = 3;
  double worst_coarse = 0.0, worst_default = 0.0;
  for (const RayCase& c : ray_cases()) {
    double min_sigma = 1e9;
    for (const auto& g : c.gs) min_sigma = std::min(min_sigma, g.sigma_m);
    const Brute bf = brute_force(c.gs, c.origin, c.dir, 2.5, static_cast<int>(2.5 / (min_sigma / 500.0)));
    const RayIntegral a = integrate_ray(c.gs, c.origin, c.dir, coarse);
    const RayIntegral b = integrate_ray(c.gs, c.origin, c.dir, exact_options());
    for (std::size_t q = 0; q < c.gs.size(); ++q) {
      if (bf.visibility[q] < 1e-3) continue;
      worst_coarse = std::max(worst_coarse, std::abs(a.visibility[q] / bf.visibility[q] - 1.0));
      worst_default = std::max(worst_default, std::abs(b.visibility[q] / bf.visibility[q] - 1.0));
    }
  }
  EXPECT_GT(worst_coarse, kVisibilityTolerance);
  EXPECT_LT(worst_default, kVisibilityTolerance);
}

// Culling at 4σ and stopping at T < 1e-3 change alpha by at most the optical
// depth the skipped Gaussians have on the ray, 5·exp(−4²/2) = 1.7e-3 each,
// and the visibility by at most 1e-3 (what light is left when the march stops).
TEST(RenderRay, CullingAndEarlyStopChangeLittle) {
  const RenderOptions fast;  // defaults: 4σ, T < 1e-4
  for (const RayCase& c : ray_cases()) {
    const RayIntegral exact = integrate_ray(c.gs, c.origin, c.dir, exact_options());
    const RayIntegral r = integrate_ray(c.gs, c.origin, c.dir, fast);
    EXPECT_NEAR(r.alpha, exact.alpha, 1.7e-3 * static_cast<double>(c.gs.size())) << c.name;
    EXPECT_NEAR(r.colour_rgb.sum(), exact.colour_rgb.sum(), 3 * (1.7e-3 * static_cast<double>(c.gs.size()) + 1e-3)) << c.name;
  }
}

TEST(RenderRay, RejectsBadInput) {
  RenderOptions bad;
  bad.supersample = 0;
  const std::vector<PosedGaussian> gs = {gaussian({0, 0, 1}, 0.03)};
  EXPECT_THROW(integrate_ray(gs, Vec3::Zero(), Vec3(0, 0, 1), bad), InputError);
  EXPECT_THROW(integrate_ray(gs, Vec3::Zero(), Vec3::Zero()), InputError);
  std::vector<PosedGaussian> neg = {gaussian({0, 0, 1}, 0.03)};
  neg[0].sigma_m = -1.0;
  EXPECT_THROW(render(neg, CameraModel(studio_pinhole()), Rigid3::identity()), InputError);
}

/// Alpha-weighted centroid of an image.
Vec2 alpha_centroid(const cv::Mat& alpha) {
  double sw = 0, su = 0, sv = 0;
  for (int v = 0; v < alpha.rows; ++v)
    for (int u = 0; u < alpha.cols; ++u) {
      const double a = alpha.at<float>(v, u);
      sw += a;
      su += a * u;
      sv += a * v;
    }
  return {su / sw, sv / sw};
}

// A single Gaussian seen through the fisheye lands (alpha-weighted centroid)
// where the OCam model's project() (world2cam) puts its centre. The blob is
// not symmetric about that point: pixel area per solid angle grows off-axis
// as α / sin α for an equidistant lens, which pulls the centroid outwards by
// Var(α)·(1/α − cot α) ≈ (1.2σ/D)²·0.4 rad ≈ 1e-4 rad ≈ 0.05 px at 60° for
// σ = 2 cm at D = 1 m (more near the rim: 0.1 px at 85°). Pixel sampling of a
// blob tens of pixels wide adds < 0.01 px. Tolerance 0.25 px.
TEST(RenderImage, FisheyeGaussianLandsWhereProjectPutsIt) {
  const OCamCamera ocam = equidistant_fisheye();
  ASSERT_GT(ocam.max_angle_rad, deg_to_rad(90.0));
  const CameraModel cam(ocam);
  const std::array<std::pair<double, double>, 5> dirs = {{{0.0, 0.0}, {30.0, 20.0}, {60.0, 135.0}, {75.0, -60.0}, {85.0, 200.0}}};
  for (const auto& [off_axis_deg, azimuth_deg] : dirs) {
    const double a = deg_to_rad(off_axis_deg), phi = deg_to_rad(azimuth_deg);
    const Vec3 centre = 1.0 * Vec3(std::sin(a) * std::cos(phi), std::sin(a) * std::sin(phi), std::cos(a));
    const std::vector<PosedGaussian> gs = {gaussian(centre, 0.02)};
    const RenderResult r = render(gs, cam, Rigid3::identity());
    const auto expected = project(cam, centre);
    ASSERT_TRUE(expected.has_value());
    const Vec2 c = alpha_centroid(r.alpha);
    EXPECT_NEAR((c - *expected).norm(), 0.0, 0.25) << off_axis_deg << "°";
    // Opaque at the centre pixel.
    const int u = static_cast<int>(std::lround(expected->x())), v = static_cast<int>(std::lround(expected->y()));
    EXPECT_GT(r.alpha.at<float>(v, u), 0.99f);
    EXPECT_EQ(r.gaussian_id.at<std::uint16_t>(v, u), 1);
    EXPECT_EQ(r.garment_id.at<std::uint8_t>(v, u), static_cast<int>(Garment::kShirt));
  }
}

TEST(RenderImage, PinholeGaussianLandsWhereProjectPutsIt) {
  const CameraModel cam(studio_pinhole());
  for (const Vec3& centre : {Vec3(0, 0, 4), Vec3(1.2, -0.9, 4.0), Vec3(-1.5, 1.1, 3.5)}) {
    const std::vector<PosedGaussian> gs = {gaussian(centre, 0.03)};
    const RenderResult r = render(gs, cam, Rigid3::identity());
    const auto expected = project(cam, centre);
    ASSERT_TRUE(expected.has_value());
    // Distortion varies little over the ~30 px blob: 0.25 px as above.
    EXPECT_NEAR((alpha_centroid(r.alpha) - *expected).norm(), 0.0, 0.25);
  }
}

// The image circle: pixels beyond the valid field of view have no ray, get
// `outside_rgb`, alpha 0 and no ids.
TEST(RenderImage, FisheyeImageCircleAndOutputRanges) {
  const OCamCamera ocam = equidistant_fisheye();
  const CameraModel cam(ocam);
  const BodyModel model;
  const Rigid3 world_from_head(Eigen::Quaterniond::Identity(), Vec3(0, 0, 1.62));
  Pose pose;
  pose[pose_index("right_elbow_flex")] = 1.0;
  pose[pose_index("left_shoulder_abduct")] = 0.6;
  const PosedBody body = model.forward(world_from_head, pose);
  const Rigid3 world_from_cam = world_from_head * default_head_from_rig() * default_rig_from_camera(true);
  RenderOptions opts;
  opts.outside_rgb = Vec3(0.0, 0.0, 0.0);
  opts.background_rgb = Vec3(0.0, 1.0, 0.0);
  const RenderResult r = render(body, cam, world_from_cam.inverse(), opts);
  const RayTable& table = *cached_ray_table(cam, 1);
  int inside = 0, body_px = 0;
  for (int v = 0; v < r.alpha.rows; ++v)
    for (int u = 0; u < r.alpha.cols; ++u) {
      const float a = r.alpha.at<float>(v, u);
      ASSERT_GE(a, 0.0f);
      ASSERT_LE(a, 1.0f);
      const bool valid = r.valid.at<std::uint8_t>(v, u) != 0;
      EXPECT_EQ(valid, table.pixel_valid(u, v));
      if (!valid) {
        ASSERT_EQ(a, 0.0f);
        ASSERT_EQ(r.colour_bgr8.at<cv::Vec3b>(v, u), cv::Vec3b(0, 0, 0));
        ASSERT_EQ(r.gaussian_id.at<std::uint16_t>(v, u), 0);
      } else {
        ++inside;
        if (a > 0.5f) {
          ++body_px;
          ASSERT_GT(r.garment_id.at<std::uint8_t>(v, u), 0);
          ASSERT_LE(r.gaussian_id.at<std::uint16_t>(v, u), kNumGaussians);
        }
      }
    }
  // The valid circle has radius ≈ 500·95/90 px (the fitted field of view).
  const double circle = kPi * std::pow(500.0 * ocam.max_angle_rad / (kPi / 2.0), 2);
  EXPECT_NEAR(inside, circle, 0.02 * circle);
  EXPECT_GT(body_px, 20000);  // the body fills a good part of the view
  // Labels: both feet and the pelvis region are seen with high alpha.
  for (Label l : {Label::kLeftKnee, Label::kRightKnee, Label::kLeftHip}) {
    const auto px = project(cam, world_from_cam.inverse() * body.labels_in_world[static_cast<std::size_t>(l)]);
    ASSERT_TRUE(px.has_value()) << label_name(l);
    EXPECT_GT(r.alpha.at<float>(static_cast<int>(std::lround(px->y())), static_cast<int>(std::lround(px->x()))), 0.9f)
        << label_name(l);
  }
}

// Where a single garment is opaque (alpha > 0.999), the colour is the
// garment's colour: Σ V_q a_q = a·(1 − T∞) up to the quadrature error (5e-4)
// plus T∞·background < 0.001 — together < 0.5 of a level; allow 1 level for
// the rounding.
TEST(RenderImage, OpaqueSingleGarmentRegionHasTheGarmentColour) {
  const CameraModel cam(studio_pinhole());
  const Vec3 colour(0.8, 0.3, 0.1);
  std::vector<PosedGaussian> limb;
  for (int i = 0; i < 12; ++i)
    limb.push_back(gaussian(Vec3(-0.25 + 0.04 * i, 0.03 * std::sin(i), 3.0), 0.05, kCentralOpticalDepth, colour, Garment::kSkin));
  RenderOptions opts;
  opts.background_rgb = Vec3(0, 1, 0);
  const RenderResult r = render(limb, cam, Rigid3::identity(), opts);
  const cv::Vec3b expected(static_cast<std::uint8_t>(std::lround(255 * colour.z())), static_cast<std::uint8_t>(std::lround(255 * colour.y())),
                           static_cast<std::uint8_t>(std::lround(255 * colour.x())));
  int opaque = 0;
  for (int v = 0; v < r.alpha.rows; ++v)
    for (int u = 0; u < r.alpha.cols; ++u)
      if (r.alpha.at<float>(v, u) > 0.999f) {
        ++opaque;
        const cv::Vec3b got = r.colour_bgr8.at<cv::Vec3b>(v, u);
        for (int c = 0; c < 3; ++c) ASSERT_NEAR(got[c], expected[c], 1) << u << "," << v;
        ASSERT_EQ(r.garment_id.at<std::uint8_t>(v, u), static_cast<int>(Garment::kSkin));
      }
  EXPECT_GT(opaque, 5000);
}

// The premultiplied colour composites over any background exactly like the
// renderer's own compositing, and threads do not change a single byte.
TEST(RenderImage, PremultipliedCompositingAndThreadsAgree) {
  const CameraModel cam(studio_pinhole());
  const BodyModel model;
  const PosedBody body = model.forward(Rigid3(Eigen::Quaterniond::Identity(), Vec3(0, 0, 1.62)), Pose());
  const Rigid3 cam_from_world = look_at(Vec3(4.0, 0.5, 1.2), Vec3(0, 0, 1.0), Vec3(0, 0, 1));
  RenderOptions one;
  one.num_threads = 1;
  one.want_premultiplied = true;
  one.background_rgb = Vec3(0.1, 0.2, 0.3);
  RenderOptions two = one;
  two.num_threads = 2;
  const RenderResult a = render(body, cam, cam_from_world, one), b = render(body, cam, cam_from_world, two);
  EXPECT_EQ(cv::norm(a.colour_bgr8, b.colour_bgr8, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.alpha, b.alpha, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.gaussian_id, b.gaussian_id, cv::NORM_INF), 0.0);
  double worst = 0.0;
  for (int v = 0; v < a.alpha.rows; v += 3)
    for (int u = 0; u < a.alpha.cols; u += 3) {
      const cv::Vec3f p = a.premultiplied_bgr.at<cv::Vec3f>(v, u);
      const double al = a.alpha.at<float>(v, u);
      for (int c = 0; c < 3; ++c)
        worst = std::max(worst, std::abs(255.0 * (p[c] + (1.0 - al) * one.background_rgb[2 - c]) -
                                         a.colour_bgr8.at<cv::Vec3b>(v, u)[c]));
    }
  EXPECT_LE(worst, 0.5 + 1e-3);
  EXPECT_GT(a.rays_integrated, 10000);
}

// The march is compiled three times (baseline target, AVX2, AVX-512 with two
// Gaussians per vector) and picked by CPU; each build must give the same
// bits (no FMA contraction, same operation order per lane), so a session
// renders identically on any x86-64 machine. Every build this CPU can run is
// compared byte for byte on a fisheye body view and on the test rays.
TEST(RenderImage, MarchBuildsAgreeBitForBit) {
  const CameraModel cam(equidistant_fisheye());
  const BodyModel model;
  const Rigid3 world_from_head(Eigen::Quaterniond::Identity(), Vec3(0, 0, 1.62));
  Pose pose;
  pose[pose_index("right_elbow_flex")] = 1.2;
  pose[pose_index("left_shoulder_abduct")] = 0.5;
  const PosedBody body = model.forward(world_from_head, pose);
  const Rigid3 cam_from_world = (world_from_head * default_head_from_rig() * default_rig_from_camera(true)).inverse();
  RenderOptions o;
  o.want_premultiplied = true;
  o.background_rgb = Vec3(0.2, 0.6, 0.3);
  const MarchIsa best = best_march_isa();
  std::vector<RenderResult> images;
  std::vector<std::vector<RayIntegral>> rays;
  for (int isa = 0; isa <= static_cast<int>(best); ++isa) {
    set_march_isa(static_cast<MarchIsa>(isa));
    ASSERT_EQ(static_cast<int>(march_isa()), isa);
    images.push_back(render(body, cam, cam_from_world, o));
    rays.emplace_back();
    for (const RayCase& c : ray_cases()) rays.back().push_back(integrate_ray(c.gs, c.origin, c.dir, exact_options()));
  }
  set_march_isa(best);
  ASSERT_EQ(march_isa(), best);
  const auto same_bytes = [](const cv::Mat& a, const cv::Mat& b) {
    if (a.size() != b.size() || a.type() != b.type()) return false;
    for (int v = 0; v < a.rows; ++v)
      if (std::memcmp(a.ptr(v), b.ptr(v), static_cast<std::size_t>(a.cols) * a.elemSize()) != 0) return false;
    return true;
  };
  EXPECT_GT(images[0].rays_integrated, 100000);
  for (std::size_t k = 1; k < images.size(); ++k) {
    EXPECT_TRUE(same_bytes(images[0].alpha, images[k].alpha)) << "isa " << k;
    EXPECT_TRUE(same_bytes(images[0].premultiplied_bgr, images[k].premultiplied_bgr)) << "isa " << k;
    EXPECT_TRUE(same_bytes(images[0].colour_bgr8, images[k].colour_bgr8)) << "isa " << k;
    EXPECT_TRUE(same_bytes(images[0].gaussian_id, images[k].gaussian_id)) << "isa " << k;
    EXPECT_TRUE(same_bytes(images[0].garment_id, images[k].garment_id)) << "isa " << k;
    for (std::size_t r = 0; r < rays[0].size(); ++r)
      for (std::size_t q = 0; q < rays[0][r].visibility.size(); ++q)
        EXPECT_EQ(rays[0][r].visibility[q], rays[k][r].visibility[q]) << "isa " << k << " ray " << r << " q " << q;
  }
}

// Supersampling averages sub-pixel rays: the total coverage (Σ alpha, the
// body's area in pixels) is the same to 0.5 %. A small camera keeps the 3×3
// ray table cheap.
TEST(RenderImage, SupersamplingKeepsCoverage) {
  PinholeCamera small = studio_pinhole();
  small.width = 320;
  small.height = 256;
  small.cx = 160.3;
  small.cy = 127.6;
  small.fx = small.fy = 280.0;
  const CameraModel cam(small);
  const std::vector<PosedGaussian> gs = {gaussian({0.1, 0, 1.0}, 0.01), gaussian({0.13, 0.01, 1.0}, 0.012)};
  RenderOptions o1, o3;
  o3.supersample = 3;
  const RenderResult a = render(gs, cam, Rigid3::identity(), o1), b = render(gs, cam, Rigid3::identity(), o3);
  const double sa = cv::sum(a.alpha)[0], sb = cv::sum(b.alpha)[0];
  EXPECT_GT(sa, 100.0);
  EXPECT_NEAR(sb, sa, 0.005 * sa);
}

}  // namespace
}  // namespace egocap::tracker

namespace egocap::tracker {
namespace {

// Nodes per σ against accuracy (printed; the chosen default must meet
// kVisibilityTolerance):
// the table is how kPanelSigmas / kQuadratureNodes were chosen.
TEST(RenderRay, QuadratureRuleTable) {
  struct Ref {
    RayCase c;
    Brute bf;
  };
  std::vector<Ref> refs;
  for (const RayCase& c : ray_cases()) {
    double min_sigma = 1e9;
    for (const auto& g : c.gs) min_sigma = std::min(min_sigma, g.sigma_m);
    refs.push_back({c, brute_force(c.gs, c.origin, c.dir, 2.5, static_cast<int>(2.5 / (min_sigma / 500.0)))});
  }
  for (int nodes = 2; nodes <= 8; ++nodes)
    for (double width : {1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0}) {
      RenderOptions o = exact_options();
      o.quadrature_nodes = nodes;
      o.panel_sigmas = width;
      double worst = 0.0;
      for (const Ref& r : refs) {
        const RayIntegral a = integrate_ray(r.c.gs, r.c.origin, r.c.dir, o);
        for (std::size_t q = 0; q < r.c.gs.size(); ++q)
          if (r.bf.visibility[q] > 1e-3) worst = std::max(worst, std::abs(a.visibility[q] / r.bf.visibility[q] - 1.0));
      }
      std::printf("nodes %d panel %.1f sigma: %.2f nodes/sigma, worst relative error %.2e\n", nodes, width,
                  nodes / width, worst);
      if (nodes == kQuadratureNodes && width == kPanelSigmas) {
        EXPECT_LT(worst, kVisibilityTolerance);
      }
    }
}

}  // namespace
}  // namespace egocap::tracker
