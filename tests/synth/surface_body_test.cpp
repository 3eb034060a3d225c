// synth's surface body (synth/surface_body.h): exact ray–primitive
// intersections, the occlusion test of labels, its fisheye view against the
// Gaussian body's, its textures, and a --body surface session's truth.
#include <unistd.h>

#include <cmath>
#include <set>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "core/image_io.h"
#include "core/json_io.h"
#include "synth/motion.h"
#include "core/random.h"
#include "synth/session_synth.h"
#include "synth/studio.h"
#include "synth/surface_body.h"
#include "synth/views.h"
#include "tests/test_paths.h"

namespace egocap::synth {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using tracker::Garment;

// ------------------------------------------------------------ intersections

TEST(SurfaceIntersection, CapsuleSideAndCap) {
  const Vec3 a(0, 0, 0), b(0, 0, 1);
  const double r = 0.2;
  // Perpendicular through the axis at mid-height: the side, at 2 ∓ r.
  RayInterval s = intersect_round_cone(Vec3(-2, 0, 0.5), Vec3(1, 0, 0), a, b, r, r);
  ASSERT_TRUE(s.hit());
  EXPECT_NEAR(s.entry, 1.8, 1e-12);
  EXPECT_NEAR(s.exit, 2.2, 1e-12);
  EXPECT_NEAR((s.entry_normal - Vec3(-1, 0, 0)).norm(), 0, 1e-12);
  // Off the axis by 0.12: chord half-length √(r² − 0.12²) = 0.16.
  s = intersect_round_cone(Vec3(-2, 0.12, 0.5), Vec3(1, 0, 0), a, b, r, r);
  EXPECT_NEAR(s.entry, 2 - 0.16, 1e-12);
  // Along the axis: the two hemispherical caps.
  s = intersect_round_cone(Vec3(0, 0, -3), Vec3(0, 0, 1), a, b, r, r);
  EXPECT_NEAR(s.entry, 3 - r, 1e-12);
  EXPECT_NEAR(s.exit, 4 + r, 1e-12);
  EXPECT_NEAR((s.entry_normal - Vec3(0, 0, -1)).norm(), 0, 1e-12);
  // Beside the cap, through the end sphere only: |p − a| = r at z = −0.1.
  s = intersect_round_cone(Vec3(-2, 0, -0.1), Vec3(1, 0, 0), a, b, r, r);
  EXPECT_NEAR(s.entry, 2 - std::sqrt(0.04 - 0.01), 1e-12);
  // Misses: parallel outside the radius, and pointing away.
  EXPECT_FALSE(intersect_round_cone(Vec3(0.25, 0, -3), Vec3(0, 0, 1), a, b, r, r).hit());
  EXPECT_FALSE(intersect_round_cone(Vec3(-2, 0.21, 0.5), Vec3(1, 0, 0), a, b, r, r).hit());
}

TEST(SurfaceIntersection, TaperedConeBand) {
  // r_a = 0.2 at z = 0, r_b = 0.1 at z = 1: sinφ = 0.1; the band's radius at
  // axial position y is (r_a − y sinφ)/cosφ, its normal (−cosφ, 0, sinφ) here.
  const Vec3 a(0, 0, 0), b(0, 0, 1);
  const double sin_phi = 0.1, cos_phi = std::sqrt(0.99);
  for (double y : {0.05, 0.5, 0.95}) {
    const RayInterval s = intersect_round_cone(Vec3(-2, 0, y), Vec3(1, 0, 0), a, b, 0.2, 0.1);
    ASSERT_TRUE(s.hit()) << y;
    const double rho = (0.2 - y * sin_phi) / cos_phi;
    EXPECT_NEAR(s.entry, 2 - rho, 1e-12) << y;
    EXPECT_NEAR(s.exit, 2 + rho, 1e-12) << y;
    EXPECT_NEAR((s.entry_normal - Vec3(-cos_phi, 0, sin_phi)).norm(), 0, 1e-12) << y;
  }
  // Beyond the thin end's tangent circle (y > 1 + r_b sinφ = 1.01): the sphere.
  const RayInterval cap = intersect_round_cone(Vec3(-2, 0, 1.05), Vec3(1, 0, 0), a, b, 0.2, 0.1);
  EXPECT_NEAR(cap.entry, 2 - std::sqrt(0.01 - 0.0025), 1e-12);
  // One sphere inside the other: the larger sphere.
  const RayInterval nested = intersect_round_cone(Vec3(-2, 0, 0), Vec3(1, 0, 0), a, Vec3(0, 0, 0.05), 0.2, 0.1);
  EXPECT_NEAR(nested.entry, 1.8, 1e-12);
}

/// Inside the convex hull of two balls ⇔ inside some ball of the linear
/// family between them: min over λ ∈ [0, 1] of |p − c(λ)| − r(λ) ≤ 0, a convex
/// function of λ, minimised by ternary search (the brute-force reference).
bool inside_round_cone(const Vec3& p, const Vec3& a, const Vec3& b, double ra, double rb) {
  auto f = [&](double l) { return (p - (a + l * (b - a))).norm() - (ra + l * (rb - ra)); };
  double lo = 0, hi = 1;
  for (int i = 0; i < 60; ++i) {
    const double m1 = lo + (hi - lo) / 3, m2 = hi - (hi - lo) / 3;
    if (f(m1) < f(m2))
      hi = m2;
    else
      lo = m1;
  }
  return f(0.5 * (lo + hi)) <= 0;
}

TEST(SurfaceIntersection, RoundConeMatchesBruteForceOnRandomRays) {
  Random rng(7);
  const Vec3 a(0.1, -0.05, 0.0), b(0.0, 0.05, 0.4);
  const double ra = 0.06, rb = 0.035;
  int hits = 0;
  for (int n = 0; n < 120; ++n) {
    const Vec3 target = a + rng.uniform() * (b - a) + Vec3(rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1),
                                                          rng.uniform(-0.1, 0.1));
    const Vec3 dir = Vec3(rng.normal(), rng.normal(), rng.normal()).normalized();
    const Vec3 o = target - 1.0 * dir;
    const RayInterval s = intersect_round_cone(o, dir, a, b, ra, rb);
    // March at 1 mm over the chord of the bounding sphere, then bisect the
    // first crossing.
    double t_in = -1;
    const RayInterval bound = intersect_sphere(o, dir, 0.5 * (a + b), 0.5 * (b - a).norm() + ra);
    for (double t = bound.entry; bound.hit() && t < bound.exit + 1e-3; t += 1e-3)
      if (inside_round_cone(o + t * dir, a, b, ra, rb)) {
        double lo = t - 1e-3, hi = t;
        for (int k = 0; k < 30; ++k) {
          const double mid = 0.5 * (lo + hi);
          (inside_round_cone(o + mid * dir, a, b, ra, rb) ? hi : lo) = mid;
        }
        t_in = hi;
        break;
      }
    if (t_in < 0) {
      // Grazing misses the 1 mm march may skip: then the exact chord is short.
      if (s.hit()) {
        EXPECT_LT(s.exit - s.entry, 2e-3) << n;
      }
      continue;
    }
    ++hits;
    ASSERT_TRUE(s.hit()) << n;
    EXPECT_NEAR(s.entry, t_in, 1e-8) << n;
  }
  EXPECT_GT(hits, 35);
}

TEST(SurfaceIntersection, EllipsoidAxesAndRandomRays) {
  const Vec3 c(0.3, -0.2, 1.0);
  const Mat3 axes = Eigen::AngleAxisd(deg_to_rad(30), Vec3(0, 0, 1)).toRotationMatrix();
  const Vec3 semi(0.3, 0.2, 0.1);
  // Along each semi-axis from 2 m away: entry 2 − s_i, normal −axis.
  for (int i = 0; i < 3; ++i) {
    const Vec3 ax = axes.col(i);
    const RayInterval s = intersect_ellipsoid(c + 2.0 * ax, -ax, c, axes, semi);
    ASSERT_TRUE(s.hit());
    EXPECT_NEAR(s.entry, 2 - semi[i], 1e-12) << i;
    EXPECT_NEAR(s.exit, 2 + semi[i], 1e-12) << i;
    EXPECT_NEAR((s.entry_normal - ax).norm(), 0, 1e-12) << i;
  }
  // Random rays: the entry point lies on the surface, the normal is the
  // normalised gradient of Σ (x_i/s_i)².
  Random rng(3);
  int hits = 0;
  for (int n = 0; n < 100; ++n) {
    const Vec3 dir = Vec3(rng.normal(), rng.normal(), rng.normal()).normalized();
    const Vec3 o = c + Vec3(rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1)) - 1.5 * dir;
    const RayInterval s = intersect_ellipsoid(o, dir, c, axes, semi);
    if (!s.hit()) continue;
    ++hits;
    const Vec3 p = axes.transpose() * (o + s.entry * dir - c);
    EXPECT_NEAR(p.cwiseQuotient(semi).squaredNorm(), 1.0, 1e-10);
    const Vec3 grad = (axes * p.cwiseQuotient(semi.cwiseProduct(semi))).normalized();
    EXPECT_NEAR((s.entry_normal - grad).norm(), 0, 1e-10);
    EXPECT_LT(s.entry_normal.dot(dir), 0);  // facing the ray
  }
  EXPECT_GT(hits, 40);
}

// ------------------------------------------------------------------ occlusion

PosedPrimitive posed_ellipsoid(Joint j, const Vec3& c, const Vec3& semi) {
  PosedPrimitive p;
  p.kind = SurfaceKind::kEllipsoid;
  p.joint = static_cast<int>(j);
  p.a = p.b = c;
  p.semi_axes = semi;
  p.bound_centre = c;
  p.bound_radius = semi.maxCoeff();
  return p;
}

PosedPrimitive posed_capsule(Joint j, const Vec3& a, const Vec3& b, double r) {
  PosedPrimitive p;
  p.kind = SurfaceKind::kRoundCone;
  p.joint = static_cast<int>(j);
  p.a = a;
  p.b = b;
  p.radius_a = p.radius_b = r;
  p.bound_centre = 0.5 * (a + b);
  p.bound_radius = 0.5 * (b - a).norm() + r;
  return p;
}

TEST(SurfaceOcclusion, OwnJointsAreTheGaussianTruthRule) {
  const tracker::BodyModel body;
  for (int l = 0; l < kNumLabels; ++l) {
    const auto own = label_own_joints(static_cast<Label>(l));
    const std::vector<bool> gaussians = label_own_segments(body, static_cast<Label>(l));
    for (std::size_t i = 0; i < gaussians.size(); ++i)
      EXPECT_EQ(gaussians[i], own[static_cast<std::size_t>(body.gaussians()[i].joint)]) << l << " " << i;
  }
  // Spelled out for the cases the rule names.
  const auto hand = label_own_joints(Label::kRightHand);
  EXPECT_TRUE(hand[static_cast<int>(Joint::kRightWrist)] && hand[static_cast<int>(Joint::kRightElbow)]);
  EXPECT_FALSE(hand[static_cast<int>(Joint::kRightShoulder)]);
  const auto head = label_own_joints(Label::kHead);
  EXPECT_EQ(std::count(head.begin(), head.end(), true), 1);
}

TEST(SurfaceOcclusion, ArmInFrontOfTheTorsoHidesALabelButNotItsOwn) {
  // A chest (spine_upper) at the origin, a right forearm (right_elbow) lying
  // across in front of it at x = 0.3, the camera at x = 1.
  PosedSurfaceBody scene;
  scene.primitives.push_back(posed_ellipsoid(Joint::kSpineUpper, Vec3::Zero(), Vec3(0.1, 0.15, 0.2)));
  scene.primitives.push_back(posed_capsule(Joint::kRightElbow, Vec3(0.3, -0.2, 0), Vec3(0.3, 0.2, 0), 0.04));
  const Vec3 eye(1, 0, 0);
  // On the chest's front, behind the forearm: hidden (the chest is its own).
  EXPECT_EQ(surface_label_visibility(scene, eye, Vec3(0.12, 0, 0), Label::kLeftShoulder), 1);
  // 10 cm higher the ray passes over the forearm (z = 0.08 at x = 0.3).
  EXPECT_EQ(surface_label_visibility(scene, eye, Vec3(0.12, 0, 0.1), Label::kLeftShoulder), 2);
  // The forearm is the elbow's and the wrist's own segment: it hides neither.
  EXPECT_EQ(surface_label_visibility(scene, eye, Vec3(0.12, 0, 0), Label::kRightElbow), 2);
  EXPECT_EQ(surface_label_visibility(scene, eye, Vec3(0.12, 0, 0), Label::kRightWrist), 2);
  EXPECT_EQ(surface_label_visibility(scene, eye, Vec3(0.12, 0, 0), Label::kRightHand), 2);
  // Inside the chest, below the forearm's shadow: the chest hides a hip label
  // (not its segment) but not a shoulder label (its parent segment).
  EXPECT_EQ(surface_label_visibility(scene, eye, Vec3(0, 0, -0.15), Label::kRightHip), 1);
  EXPECT_EQ(surface_label_visibility(scene, eye, Vec3(0, 0, -0.15), Label::kRightShoulder), 2);
  // A primitive beyond the label does not count.
  EXPECT_EQ(surface_label_visibility(scene, eye, Vec3(0.5, 0, 0), Label::kLeftShoulder), 2);
  // Growing the occluders by 1 cm catches a ray that passes 0.5 cm above the forearm.
  const Vec3 grazing(0.12, 0, 0.045 * 0.88 / 0.7);
  EXPECT_EQ(surface_label_visibility(scene, eye, grazing, Label::kLeftShoulder), 2);
  scene.primitives[1].radius_a = scene.primitives[1].radius_b = 0.05;
  EXPECT_EQ(surface_label_visibility(scene, eye, grazing, Label::kLeftShoulder), 1);
}

TEST(SurfaceOcclusion, ForearmAcrossTheRealBodyHidesTheHip) {
  // The subject's surface body with the right forearm flexed across the belly;
  // a camera on the line from the left hip label through the forearm's middle.
  const tracker::BodyModel skeleton = subject_body(2, 0);
  const SurfaceBody surface = surface_subject_body(2, 0, skeleton);
  tracker::Pose pose;
  // The upper arm forward by 40° keeps the wrist off the belly (a wrist
  // resting in the abdomen's solid would be hidden by it, rightly).
  pose[tracker::pose_index("right_shoulder_flex")] = deg_to_rad(40);
  pose[tracker::pose_index("right_elbow_flex")] = deg_to_rad(100);
  double best_y = -1e9;
  tracker::PosedBody posed;
  for (double twist : {-80.0, 80.0}) {  // the internal rotation is one of the two signs
    tracker::Pose p = pose;
    p[tracker::pose_index("right_shoulder_twist")] = deg_to_rad(twist);
    const tracker::PosedBody b = skeleton.forward(Rigid3::identity(), p);
    const double y = b.labels_in_world[static_cast<int>(Label::kRightWrist)].y();
    if (y > best_y) {
      best_y = y;
      posed = b;
    }
  }
  const Vec3 elbow = posed.world_from_joint[static_cast<int>(Joint::kRightElbow)].translation;
  const Vec3 wrist = posed.world_from_joint[static_cast<int>(Joint::kRightWrist)].translation;
  ASSERT_GT(wrist.y(), elbow.y() + 0.1);  // the forearm points across to the left
  const PosedSurfaceBody body = surface.pose(posed.world_from_joint);
  const Vec3 hip = posed.labels_in_world[static_cast<int>(Label::kLeftHip)];
  const Vec3 mid_forearm = 0.5 * (elbow + wrist);
  const Vec3 eye = hip + 1.2 * (mid_forearm - hip).normalized();
  EXPECT_EQ(surface_label_visibility(body, eye, hip, Label::kLeftHip), 1);
  // The forearm is the right wrist's own segment: seen from in front, it
  // does not hide the wrist label inside it.
  const Vec3 wrist_label = posed.labels_in_world[static_cast<int>(Label::kRightWrist)];
  const Vec3 eye2 = wrist_label + Vec3(1.0, 0.0, 0.2);
  EXPECT_EQ(surface_label_visibility(body, eye2, wrist_label, Label::kRightWrist), 2);
  // Counting every segment, the forearm's own flesh would hide the wrist.
  EXPECT_TRUE(segment_blocked(body, eye2, wrist_label, std::array<bool, kNumJoints>{}));
}

// ------------------------------------------------------------------ rendering

/// A reduced fisheye rig (320 × 256) on the subject, in a walking pose.
struct Scene {
  tracker::BodyModel skeleton = subject_body(1, 0);
  SurfaceBody surface = surface_subject_body(1, 0, skeleton);
  HeadRig rig;
  tracker::PosedBody posed;
  Rigid3 world_from_rig;
  explicit Scene(double t_s = 0.4) {
    HeadRigOptions o;
    o.width = 320;
    o.height = 256;
    rig = make_head_rig(o, 1);
    const MotionSample s = make_builtin_motion("walk", skeleton)(t_s);
    posed = skeleton.forward(s.world_from_head, s.pose);
    world_from_rig = s.world_from_head * rig.head_from_rig;
  }
  Rigid3 cam_from_world(int c) const { return (world_from_rig * rig.rig_from_fisheye[static_cast<std::size_t>(c)]).inverse(); }
  const CameraModel& camera(int c) const { return rig.fisheyes[static_cast<std::size_t>(c)].model; }
};

TEST(SurfaceRender, SilhouetteOverlapsTheGaussianBody) {
  const Scene sc;
  const PosedSurfaceBody body = sc.surface.pose(sc.posed.world_from_joint);
  for (int c = 0; c < 2; ++c) {
    tracker::RenderResult layer;
    render_surface_into(body, *tracker::cached_ray_table(sc.camera(c), 1), sc.cam_from_world(c), {}, layer);
    tracker::RenderOptions ro;
    ro.want_colour = false;
    const tracker::RenderResult g = tracker::render(sc.posed, sc.camera(c), sc.cam_from_world(c), ro);
    int both = 0, either = 0, surface_px = 0, gaussian_px = 0;
    for (int v = 0; v < layer.alpha.rows; ++v)
      for (int u = 0; u < layer.alpha.cols; ++u) {
        const bool s = layer.alpha.at<float>(v, u) >= 0.5f, q = g.alpha.at<float>(v, u) >= 0.5f;
        both += s && q;
        either += s || q;
        surface_px += s;
        gaussian_px += q;
        // Every body pixel has a garment; no garment off the body.
        EXPECT_EQ(s, layer.garment_id.at<std::uint8_t>(v, u) != 0);
      }
    // Not empty: the body covers 13 % of the image (10.6-10.9 k px here).
    EXPECT_GT(surface_px, 0.10 * 320 * 256) << c;
    // The same person, not the same model: measured IoU 0.85 with the
    // Gaussian body's alpha ≥ 0.5 in both cameras (0.86-0.87 at 1280 × 1024 in
    // another pose), and 0.85 of its area: the overlapping Gaussians' 50 %
    // edge lies outside these anthropometric radii.
    const double iou = static_cast<double>(both) / either;
    std::printf("camera %d: IoU %.3f, surface/Gaussian area %.3f, %d px\n", c, iou,
                static_cast<double>(surface_px) / gaussian_px, surface_px);
    EXPECT_GT(iou, 0.78) << c;
    EXPECT_LT(iou, 0.93) << c;
    EXPECT_NEAR(static_cast<double>(surface_px) / gaussian_px, 0.85, 0.06) << c;
  }
}

TEST(SurfaceRender, TexturesVaryAndTheImageDoesNotDependOnThreads) {
  const Scene sc;
  const PosedSurfaceBody body = sc.surface.pose(sc.posed.world_from_joint);
  // The same body in plain colours without grain, for contrast.
  Random look_rng(5);
  SurfaceLook plain = random_surface_look(look_rng, sc.skeleton.appearance());
  for (SurfaceTexture* t : {&plain.skin, &plain.hair, &plain.shirt, &plain.trousers, &plain.shoes}) {
    t->pattern = Pattern::kPlain;
    t->grain = 0;
  }
  const PosedSurfaceBody flat = SurfaceBody(sc.skeleton, sc.surface.shape(), plain).pose(sc.posed.world_from_joint);
  const auto rays = tracker::cached_ray_table(sc.camera(0), 1);
  tracker::RenderResult one, two, untextured;
  SurfaceRenderOptions o1, o2;
  o1.num_threads = 1;
  o2.num_threads = 2;
  render_surface_into(body, *rays, sc.cam_from_world(0), o1, one);
  render_surface_into(body, *rays, sc.cam_from_world(0), o2, two);
  render_surface_into(flat, *rays, sc.cam_from_world(0), o1, untextured);
  EXPECT_EQ(cv::norm(one.premultiplied_bgr, two.premultiplied_bgr, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(one.garment_id, two.garment_id, cv::NORM_INF), 0.0);
  // Within each garment, the shaded colour's spread (std of the unshaded
  // brightness ratio textured / plain, so shading cancels): the shirt's
  // stripes or checks and the trousers' pattern swing it by tens of percent,
  // skin grain by a few.
  for (Garment g : {Garment::kShirt, Garment::kTrousers, Garment::kSkin}) {
    double sum = 0, sum2 = 0;
    int n = 0;
    std::set<int> levels;
    for (int v = 0; v < one.alpha.rows; ++v)
      for (int u = 0; u < one.alpha.cols; ++u) {
        if (one.garment_id.at<std::uint8_t>(v, u) != static_cast<int>(g) || one.alpha.at<float>(v, u) < 1) continue;
        const cv::Vec3f a = one.premultiplied_bgr.at<cv::Vec3f>(v, u), b = untextured.premultiplied_bgr.at<cv::Vec3f>(v, u);
        const double ratio = (a[0] + a[1] + a[2]) / std::max(1e-6f, b[0] + b[1] + b[2]);
        sum += ratio;
        sum2 += ratio * ratio;
        ++n;
        levels.insert(static_cast<int>(std::lround(255 * a[1])));
      }
    ASSERT_GT(n, 300) << static_cast<int>(g);
    const double mean = sum / n, sd = std::sqrt(std::max(0.0, sum2 / n - mean * mean));
    std::printf("garment %d: %d px, brightness ratio sd %.4f, %zu green levels\n", static_cast<int>(g), n, sd, levels.size());
    // Measured (seed 1: striped shirt, woven trousers): shirt 0.27, trousers
    // 0.070, skin 0.019.
    if (g == Garment::kSkin) {
      EXPECT_NEAR(sd, 0.019, 0.01);
    } else {
      EXPECT_GT(sd, g == Garment::kShirt ? 0.2 : 0.05) << static_cast<int>(g);
    }
    EXPECT_GT(levels.size(), 20u) << static_cast<int>(g);
  }
}

// -------------------------------------------------------------- the session

TEST(SurfaceSession, TruthSaysWhichBodyAndItsVisibilityIsTheSurfaces) {
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / ("synth_surface_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  SynthOptions o;
  o.out_dir = dir;
  o.frames = 2;
  o.calibration_frames = 0;
  o.cameras = 2;
  o.width = 320;
  o.height = 256;
  o.quiet = true;
  o.body = "surface";
  synthesize_session(o);
  const json studio = read_json_file(dir / "truth/studio.json");
  validate_json(studio, "truth-studio", "studio.json");
  EXPECT_EQ(studio.at("body"), "surface");
  const Scene sc(0.0);  // frame 0 of the walk, seed 1: the session's subject
  const PosedSurfaceBody body = sc.surface.pose(sc.posed.world_from_joint);
  int labelled = 0;
  for (int c = 0; c < 2; ++c) {
    const json labels = read_json_file(dir / "truth/walk" / ("labels2d_" + sc.rig.fisheyes[static_cast<std::size_t>(c)].name + ".json"));
    validate_json(labels, "truth-labels2d", "labels2d");
    const json& f0 = labels.at("frames").at(0);
    const Vec3 eye = sc.cam_from_world(c).inverse().translation;
    for (int l = 0; l < kNumLabels; ++l) {
      const int vis = f0.at("keypoints").at(l).at(2);
      if (vis == 0) continue;
      ++labelled;
      EXPECT_EQ(vis, surface_label_visibility(body, eye, sc.posed.labels_in_world[static_cast<std::size_t>(l)],
                                              static_cast<Label>(l)))
          << c << " " << l;
      // Shrinking the occluders never hides more, growing never hides less.
      const int grown = f0.at("visibility_occluders_grown_1cm").at(l), shrunk = f0.at("visibility_occluders_shrunk_1cm").at(l);
      EXPECT_LE(grown, vis);
      EXPECT_GE(shrunk, vis);
    }
  }
  EXPECT_GT(labelled, 20);
  // The alpha truth is the surface body's (binary without supersampling).
  const cv::Mat alpha = read_image_opencv(dir / "truth/walk/alpha_fisheye_left/000000.png", cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(alpha.empty());
  EXPECT_EQ(cv::countNonZero(alpha > 0) - cv::countNonZero(alpha == 255), 0);
  EXPECT_GT(cv::countNonZero(alpha), 3000);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace egocap::synth
