#pragma once
// Scenes shared by the tracker's tests (energy_test.cpp, energy_e2e_test.cpp):
// the default body rendered by the renderer into two fisheye views on a green
// backdrop, a few poses, a perfect detector, and a gradient check against
// central differences.

#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "testing/tracker_cameras.h"
#include "testing/tracker_scenes.h"
#include "tracker/energy.h"
#include "tracker/render.h"

namespace egocap::tracker {

inline Pose random_pose_near(const Pose& centre, double spread_rad, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-spread_rad, spread_rad);
  Pose p = centre;
  for (int k = 0; k < kNumPoseParams; ++k) p[k] += u(rng);
  return clamp_to_limits(p);
}

/// Options for checks against central differences. Culling at 4σ drops a
/// Gaussian from a ray once the optical depth it adds there falls below
/// 1.7e-3, and the march stops below T = 1e-3: both make E jump by ~1e-7
/// where a ray crosses the boundary, which a central difference of step 2e-5
/// sees as a gradient error of ~1e-2 for the torso's parameters (many
/// Gaussians, many rays). At 6σ and T = 1e-6 the jumps are below 1e-10.
inline EnergyOptions difference_check_options() {
  EnergyOptions eo;
  eo.resolution = 64;
  eo.panel_sigmas = 4.0;
  eo.cull_sigmas = 6.0;
  eo.min_transmittance = 1e-6;
  return eo;
}

/// Analytic ∂E/∂θ against central differences, on poses whose limbs overlap.
inline void expect_gradient_matches(const PoseEnergy& energy, const Pose& at, const std::string& what,
                             const PoseEnergy* differenced = nullptr) {
  PoseGradient analytic{};
  energy.evaluate(at, &analytic);
  if (differenced == nullptr) differenced = &energy;
  double scale = 0.0;
  for (double g : analytic) scale = std::max(scale, std::abs(g));
  ASSERT_GT(scale, 0.0) << what;
  const double h = 2e-5;
  double worst = 0.0;
  int worst_k = -1;
  for (int k = 0; k < kNumPoseParams; ++k) {
    Pose plus = at, minus = at;
    plus[k] += h;
    minus[k] -= h;
    const double fd = (differenced->evaluate(plus).total() - differenced->evaluate(minus).total()) / (2 * h);
    const double err = std::abs(fd - analytic[static_cast<std::size_t>(k)]);
    if (err > worst) {
      worst = err;
      worst_k = k;
    }
    // Each entry within 1 % of itself plus 0.5 % of the largest (measured: 0.36 % at worst).
    EXPECT_NEAR(analytic[static_cast<std::size_t>(k)], fd, 0.01 * std::abs(fd) + 0.005 * scale)
        << what << " parameter " << pose_dofs()[static_cast<std::size_t>(k)].name;
  }
  std::printf("%s: largest |grad| %.4g, worst |analytic - central| %.3g (%.2f %% of largest) at %s\n", what.c_str(),
              scale, worst, 100.0 * worst / scale,
              worst_k >= 0 ? std::string(pose_dofs()[static_cast<std::size_t>(worst_k)].name).c_str() : "-");
}

inline double mean_joint_error_m(const std::array<Vec3, kNumLabels>& a, const std::array<Vec3, kNumLabels>& b) {
  double sum = 0.0;
  for (int l = 1; l < kNumLabels; ++l) sum += (a[static_cast<std::size_t>(l)] - b[static_cast<std::size_t>(l)]).norm();
  return sum / (kNumLabels - 1);  // the 17 labels the paper averages: head excluded
}

/// The 18 labels of `pose` projected into each view: a perfect detector.
inline std::vector<std::vector<Detection>> perfect_detections(const BodyModel& body, const Pose& pose,
                                                       const std::vector<TrackerView>& views) {
  const PosedBody posed = body.forward(Rigid3::identity(), pose);
  std::vector<std::vector<Detection>> out(views.size());
  for (std::size_t v = 0; v < views.size(); ++v)
    for (int l = 0; l < kNumLabels; ++l) {
      const auto uv = project(views[v].camera, views[v].head_from_camera.inverse() * posed.labels_in_world[static_cast<std::size_t>(l)]);
      if (uv && in_image(views[v].camera, *uv)) out[v].push_back({static_cast<Label>(l), *uv, 1.0});
    }
  return out;
}


}  // namespace egocap::tracker
