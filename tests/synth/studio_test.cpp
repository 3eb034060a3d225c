// The studio's hardware: fisheye lens fits, static camera layout, rig geometry,
// mocap export (re-parsed by a minimal reader in this test).
#include <cmath>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include <sstream>

#include "core/camera_io.h"
#include "core/ocam_polynomial.h"
#include "synth/lens.h"
#include "synth/mocap.h"
#include "synth/motion.h"
#include "synth/session_synth.h"
#include "synth/studio.h"
#include "tests/test_paths.h"
#include "tracker/render.h"

namespace egocap::synth {
namespace {

TEST(FisheyeLens, FitsTheToolboxTolerancesAndCoversHalfASphere) {
  const FisheyeLensOptions o;
  const OCamCamera cam = make_fisheye_lens(o);
  ASSERT_GE(cam.pol.size(), 3u);
  EXPECT_EQ(cam.pol[1], 0.0);  // the toolbox forces a1 = 0
  EXPECT_LT(cam.pol[0], 0.0);  // points in front of the lens have z < 0
  // invpol agrees with the inverse of pol to the toolbox's 0.01 px over the fitted range.
  EXPECT_LT(inverse_polynomial_error_px(cam, o.fit_max_angle_rad), 0.01);
  // The derived valid field of view covers at least the 180° lens. derive_valid_fov
  // may go past the fitted 95° where invpol still agrees with pol to 0.05 px (the
  // two fitted polynomials stay consistent a little beyond the fit), never past the
  // toolbox's θ ≤ 1.2 rad cap (α ≤ 158.8°); for this lens it stops near 103°.
  EXPECT_GE(rad_to_deg(cam.max_angle_rad), 90.0);
  EXPECT_LE(rad_to_deg(cam.max_angle_rad), 110.0);
  EXPECT_LT(inverse_polynomial_error_px(cam, cam.max_angle_rad), 0.05);
  // A ray 90° off the axis lands on the ~1000 px image circle (within the 1 % affine tweak).
  const Vec3 side(std::sin(deg_to_rad(90.0)), 0.0, std::cos(deg_to_rad(90.0)));
  const auto uv = cam.project(side);
  ASSERT_TRUE(uv);
  const double r = std::hypot(uv->x() - cam.yc, uv->y() - cam.xc);
  EXPECT_NEAR(r, 500.0, 5.0);
  // Project/unproject agree (pol vs invpol) to 0.01 px across the field of view.
  for (double a_deg = 0; a_deg <= 90.0; a_deg += 7.5) {
    for (double phi = 0; phi < 2 * kPi; phi += 0.7) {
      const double a = deg_to_rad(a_deg);
      const Vec3 ray(std::sin(a) * std::cos(phi), std::sin(a) * std::sin(phi), std::cos(a));
      const auto p = cam.project(ray);
      ASSERT_TRUE(p);
      const auto back = cam.unproject(*p);
      ASSERT_TRUE(back);
      const auto p2 = cam.project(*back);
      ASSERT_TRUE(p2);
      EXPECT_LT((*p2 - *p).norm(), 0.01) << a_deg << " deg";
    }
  }
}

TEST(FisheyeLens, SavesAndLoadsAsCalibResults) {
  const OCamCamera cam = make_fisheye_lens(FisheyeLensOptions{});
  const std::filesystem::path dir = std::filesystem::path(EGOCAP_TEST_TMP) / "synth_lens";
  std::filesystem::create_directories(dir);
  save_ocam_txt(cam, dir / "calib_results.txt");
  const OCamCamera back = load_ocam_txt(dir / "calib_results.txt");
  EXPECT_NEAR(back.max_angle_rad, cam.max_angle_rad, 1e-6);
  const Vec3 p(0.3, -0.2, 0.5);
  EXPECT_LT((*back.project(p) - *cam.project(p)).norm(), 1e-9);
}

TEST(StaticCameras, RingLooksAtTheVolumeCentre) {
  StaticCameraOptions o;
  const auto cams = make_static_cameras(o, 7);
  ASSERT_EQ(cams.size(), 8u);
  for (const auto& c : cams) {
    const auto& pin = std::get<PinholeCamera>(c.model);
    EXPECT_GE(pin.fx, 1000.0);
    EXPECT_LE(pin.fx, 1200.0);
    EXPECT_LE(std::abs(pin.distortion[0]), 0.1);
    const Vec3 centre = c.cam_from_world->inverse().translation;
    const double radius = std::hypot(centre.x(), centre.y());
    EXPECT_GE(radius, 3.5 - 1e-9);
    EXPECT_LE(radius, 4.0 + 1e-9);
    EXPECT_GE(centre.z(), 1.6 - 1e-9);
    EXPECT_LE(centre.z(), 2.6 + 1e-9);
    // The look-at point projects onto the principal point up to the distortion (which is
    // zero on the axis): within 1e-6 px.
    const auto uv = pin.project(*c.cam_from_world * o.look_at_world_m);
    ASSERT_TRUE(uv);
    EXPECT_NEAR(uv->x(), pin.cx, 1e-6);
    EXPECT_NEAR(uv->y(), pin.cy, 1e-6);
  }
  // Same seed, same cameras; another seed, other cameras.
  const auto again = make_static_cameras(o, 7);
  EXPECT_EQ(std::get<PinholeCamera>(again[3].model).fx, std::get<PinholeCamera>(cams[3].model).fx);
  const auto other = make_static_cameras(o, 8);
  EXPECT_NE(std::get<PinholeCamera>(other[3].model).fx, std::get<PinholeCamera>(cams[3].model).fx);
}

TEST(HeadRig, BaselineAndBoardFacing) {
  HeadRigOptions o;
  const HeadRig rig = make_head_rig(o, 3);
  ASSERT_EQ(rig.fisheyes.size(), 2u);
  EXPECT_NEAR((rig.rig_from_fisheye[0].translation - rig.rig_from_fisheye[1].translation).norm(), 0.35, 1e-12);
  // Optical axes point down (rig z up) and the board's printed side faces up and back.
  for (const auto& t : rig.rig_from_fisheye) EXPECT_LT((t.rotation_matrix() * Vec3::UnitZ()).z(), -0.9);
  const Vec3 front_normal = -(rig.rig_from_board.rotation_matrix() * Vec3::UnitZ());
  EXPECT_GT(front_normal.z(), 0.5);
  EXPECT_LT(front_normal.x(), -0.5);
}

// The wearer's own head must not dominate the fisheye views (paper, Fig. 1:
// the body below, the head out of view): render the head's Gaussians alone
// and the whole body through both lenses over a walk, and compare the pixels
// of the image circle they cover (alpha ≥ 0.5). Measured (1280×1024, walk at
// 0.5 s, left lens): head 5.9 % of the circle with the boom 0.25 m in front of
// the head, 12.5 % with the former 0.12 m mount; the body ≈ 21 %.
TEST(HeadRig, HeadStaysAtTheRimAndTheBodyFillsTheView) {
  HeadRigOptions o;
  o.width = 320;
  o.height = 256;
  const HeadRig rig = make_head_rig(o, 1);
  const tracker::BodyModel body = subject_body(1, 0);
  const Motion motion = make_builtin_motion("walk", body);
  for (double t : {0.0, 0.5, 1.0}) {
    const MotionSample ms = motion(t);
    const tracker::PosedBody posed = body.forward(ms.world_from_head, ms.pose);
    std::vector<tracker::PosedGaussian> head;
    for (size_t i = 0; i < posed.gaussians.size(); ++i)
      if (body.gaussians()[i].joint == Joint::kHead) head.push_back(posed.gaussians[i]);
    ASSERT_FALSE(head.empty());
    for (size_t k = 0; k < 2; ++k) {
      const Rigid3 cam_from_world = (ms.world_from_head * rig.head_from_rig * rig.rig_from_fisheye[k]).inverse();
      const auto whole = tracker::render(posed, rig.fisheyes[k].model, cam_from_world);
      const auto only_head = tracker::render(std::span<const tracker::PosedGaussian>(head), rig.fisheyes[k].model,
                                             cam_from_world);
      const double circle = cv::countNonZero(whole.valid);
      const double head_frac = cv::countNonZero(only_head.alpha >= 0.5) / circle;
      const double body_frac = cv::countNonZero(whole.alpha >= 0.5) / circle;
      EXPECT_LT(head_frac, 0.09) << "t " << t << " camera " << k;
      EXPECT_GT(body_frac, 0.12) << "t " << t << " camera " << k;
      EXPECT_GT(body_frac, 2.0 * head_frac) << "t " << t << " camera " << k;
      // The head shows (if at all) in the top third: image up = backwards.
      const cv::Moments m = cv::moments(only_head.alpha, false);
      if (m.m00 > 1.0) {
        EXPECT_LT(m.m01 / m.m00, o.height / 3.0) << "t " << t << " camera " << k;
      }
    }
  }
}

// A minimal BVH reader for this test (the test executable links synth only, not
// annotate): hierarchy with OFFSET/CHANNELS/End Site, rotation channels applied
// in file order (R = R_c1 R_c2 R_c3), root position channels, FK to world.
struct TestBvh {
  std::vector<std::string> names;
  std::vector<int> parent;
  std::vector<Vec3> offset;
  std::vector<std::vector<std::string>> channels;
  std::vector<std::vector<double>> frames;
  double frame_time = 0;
  int find(const std::string& n) const {
    for (size_t i = 0; i < names.size(); ++i)
      if (names[i] == n) return static_cast<int>(i);
    return -1;
  }
  std::vector<Vec3> fk(int f, double metres_per_unit) const {
    std::vector<Vec3> pos(names.size());
    std::vector<Mat3> rot(names.size());
    size_t col = 0;
    for (size_t j = 0; j < names.size(); ++j) {
      Vec3 t = offset[j];
      Mat3 r = Mat3::Identity();
      for (const std::string& c : channels[j]) {
        const double v = frames[f][col++];
        if (c == "Xposition") t.x() = v;
        else if (c == "Yposition") t.y() = v;
        else if (c == "Zposition") t.z() = v;
        else {
          const Vec3 axis = c[0] == 'X' ? Vec3::UnitX() : c[0] == 'Y' ? Vec3::UnitY() : Vec3::UnitZ();
          r = r * Eigen::AngleAxisd(deg_to_rad(v), axis).toRotationMatrix();
        }
      }
      if (parent[j] < 0) {
        pos[j] = t;
        rot[j] = r;
      } else {
        pos[j] = pos[parent[j]] + rot[parent[j]] * t;
        rot[j] = rot[parent[j]] * r;
      }
    }
    for (auto& p : pos) p *= metres_per_unit;
    return pos;
  }
};

TestBvh parse_test_bvh(const std::string& text) {
  TestBvh b;
  std::istringstream in(text);
  std::string tok;
  std::vector<int> stack;
  int last = -1;
  while (in >> tok) {
    if (tok == "ROOT" || tok == "JOINT") {
      std::string name;
      in >> name;
      b.names.push_back(name);
      b.parent.push_back(stack.empty() ? -1 : stack.back());
      b.offset.emplace_back(Vec3::Zero());
      b.channels.emplace_back();
      last = static_cast<int>(b.names.size()) - 1;
    } else if (tok == "End") {
      in >> tok;  // Site
      b.names.push_back(b.names[stack.back()] + ".end");
      b.parent.push_back(stack.back());
      b.offset.emplace_back(Vec3::Zero());
      b.channels.emplace_back();
      last = static_cast<int>(b.names.size()) - 1;
    } else if (tok == "{") {
      stack.push_back(last);
    } else if (tok == "}") {
      stack.pop_back();
    } else if (tok == "OFFSET") {
      in >> b.offset[last].x() >> b.offset[last].y() >> b.offset[last].z();
    } else if (tok == "CHANNELS") {
      int n = 0;
      in >> n;
      for (int i = 0; i < n; ++i) {
        in >> tok;
        b.channels[last].push_back(tok);
      }
    } else if (tok == "MOTION") {
      int frames = 0;
      in >> tok >> frames >> tok >> tok >> b.frame_time;  // Frames: N Frame Time: dt
      size_t cols = 0;
      for (const auto& c : b.channels) cols += c.size();
      b.frames.assign(frames, std::vector<double>(cols));
      for (auto& row : b.frames)
        for (double& v : row) in >> v;
      break;
    }
  }
  return b;
}

// The BVH, parsed again, reproduces the body's labels: exactly
// (print precision) without noise, and with the configured noise otherwise.
double bvh_label_rms(double noise_m, double* max_err) {
  const tracker::BodyModel body = subject_body(5, 0);
  const Motion motion = make_builtin_motion("gesture", body);
  MocapOptions mo;
  mo.noise_sigma_m = noise_m;
  const MocapExport ex = export_mocap_bvh(body, motion, 1.0, mo, 11);
  const TestBvh bvh = parse_test_bvh(ex.bvh_text);
  EXPECT_EQ(static_cast<int>(bvh.frames.size()), ex.num_frames);
  EXPECT_NEAR(bvh.frame_time, 1.0 / mo.frame_rate_hz, 1e-8);
  EXPECT_EQ(bvh.names.front(), "Hips");
  // mocap (y up) -> world: x_w = z_m, y_w = x_m, z_w = y_m.
  auto to_world = [](const Vec3& p) { return Vec3(p.z(), p.x(), p.y()); };
  double ss = 0, worst = 0;
  int n = 0;
  for (int k = 0; k < static_cast<int>(bvh.frames.size()); k += 7) {
    const auto fk = bvh.fk(k, mo.metres_per_unit);
    const MotionSample s = motion(k / mo.frame_rate_hz - mo.mocap_offset_s);  // t_video = t_mocap − offset
    const auto posed = body.forward(s.world_from_head, s.pose);
    for (int l = 0; l < kNumLabels; ++l) {
      Vec3 p;
      if (l == 0) {
        p = 0.5 * (fk[bvh.find("Head")] + fk[bvh.find("Head.end")]);
      } else {
        const int idx = bvh.find(mocap_label_sources()[l]);
        EXPECT_GE(idx, 0) << mocap_label_sources()[l];
        p = fk[idx];
      }
      const double e = (to_world(p) - posed.labels_in_world[l]).norm();
      ss += e * e;
      worst = std::max(worst, e);
      ++n;
    }
  }
  *max_err = worst;
  return std::sqrt(ss / n);
}

TEST(Mocap, BvhReproducesTheLabelsWithoutNoise) {
  double worst = 0;
  const double rms = bvh_label_rms(0.0, &worst);
  // Offsets printed to 1e-4 mm and angles to 1e-6 deg: errors far below 0.01 mm.
  EXPECT_LT(worst, 1e-5);
  EXPECT_LT(rms, 1e-5);
}

TEST(Mocap, BvhNoiseMatchesTheConfiguredSigma) {
  double worst = 0;
  const double sigma = 0.015;
  const double rms = bvh_label_rms(sigma, &worst);
  // Per-axis sigma: the 3-D error of a joint whose position was drawn directly is
  // sigma·√3 RMS; re-aimed children also carry the part of their parent's error
  // along the bone, so allow up to 2·√3 σ, and at least σ (the noise is there).
  EXPECT_GT(rms, sigma);
  EXPECT_LT(rms, 2.0 * std::sqrt(3.0) * sigma);
  EXPECT_LT(worst, 10 * sigma);
}

TEST(Motion, BuiltinsKeepTheFeetOnTheFloorAndStayInLimits) {
  const tracker::BodyModel body = subject_body(2, 0);
  for (const auto& name : builtin_motion_names()) {
    const Motion m = make_builtin_motion(name, body);
    double lowest = 1e9;
    for (double t = 0; t < 4.0; t += 0.25) {
      const MotionSample s = m(t);
      EXPECT_LT(tracker::limit_violation(s.pose), 1e-12) << name;
      const auto posed = body.forward(s.world_from_head, s.pose);
      const double z = std::min(posed.labels_in_world[static_cast<int>(Label::kLeftFoot)].z(),
                                posed.labels_in_world[static_cast<int>(Label::kRightFoot)].z());
      EXPECT_GT(z, -0.06) << name << " t=" << t;
      lowest = std::min(lowest, z);
      // Stays inside the capture volume.
      EXPECT_LT(std::hypot(s.world_from_head.translation.x(), s.world_from_head.translation.y()), 1.5);
    }
    EXPECT_LT(lowest, 0.05) << name;
  }
}

TEST(Motion, TrackedMotionRecoversABuiltinFromItsLabels) {
  const tracker::BodyModel body = subject_body(4, 0);
  const Motion truth = make_builtin_motion("crouch", body);
  LabelTrack track;
  track.observed.fill(true);
  for (int i = 0; i < 6; ++i) {
    const double t = i * 0.4;
    const MotionSample s = truth(t);
    track.times_s.push_back(t);
    track.positions_m.push_back(body.forward(s.world_from_head, s.pose).labels_in_world);
  }
  double rms = 1;
  const Motion fitted = make_tracked_motion(track, body, &rms);
  // The same body is fitted to its own labels: the residual is the LM tolerance
  // plus the 0.02 m/rad pull to rest, well below a centimetre.
  EXPECT_LT(rms, 0.01);
  const MotionSample s = fitted(0.8);
  const auto p = body.forward(s.world_from_head, s.pose);
  const auto q = body.forward(truth(0.8).world_from_head, truth(0.8).pose);
  for (int l = 0; l < kNumLabels; ++l) EXPECT_LT((p.labels_in_world[l] - q.labels_in_world[l]).norm(), 0.02) << l;
}

}  // namespace
}  // namespace egocap::synth
