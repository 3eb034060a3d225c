#include "synth/surface_body.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <thread>

#include "core/random.h"

namespace egocap::synth {
namespace {

using tracker::Garment;

/// Ambient share of the shading: the studio's lights fill the shadows, and a
/// keyer (augment) must still see the shirt under the arms.
constexpr double kAmbient = 0.55;
/// Smallest radius or semi-axis a shrunk primitive keeps, metres.
constexpr double kMinRadiusM = 0.002;

/// The studio light's direction (world, unit, pointing to the light): above,
/// a little in front of the volume's +x side.
Vec3 light_direction() { return Vec3(0.3, 0.2, 1.0).normalized(); }

/// Roots of A t² + B t + C = 0 (real ones), the numerically stable form.
int solve_quadratic(double a, double b, double c, double& t0, double& t1) {
  if (std::abs(a) < 1e-14) {
    if (std::abs(b) < 1e-300) return 0;
    t0 = t1 = -c / b;
    return 1;
  }
  const double disc = b * b - 4 * a * c;
  if (disc < 0) return 0;
  const double q = -0.5 * (b + std::copysign(std::sqrt(disc), b));
  t0 = q / a;
  t1 = std::abs(q) > 1e-300 ? c / q : t0;
  if (t0 > t1) std::swap(t0, t1);
  return 2;
}

/// Hash of an integer lattice point to [0, 1) (SplitMix64's finaliser, core/random.h).
double lattice_value(std::int64_t x, std::int64_t y, std::int64_t z) {
  std::uint64_t h = static_cast<std::uint64_t>(x) * 0x9E3779B97F4A7C15ULL ^
                    static_cast<std::uint64_t>(y) * 0xC2B2AE3D27D4EB4FULL ^
                    static_cast<std::uint64_t>(z) * 0x165667B19E3779F9ULL;
  return unit_interval(mix64(h));
}

/// Value noise in [0, 1): lattice values blended with a smoothstep (C1).
double value_noise(const Vec3& p) {
  const double fx = std::floor(p.x()), fy = std::floor(p.y()), fz = std::floor(p.z());
  const auto ix = static_cast<std::int64_t>(fx), iy = static_cast<std::int64_t>(fy),
             iz = static_cast<std::int64_t>(fz);
  auto smooth = [](double t) { return t * t * (3 - 2 * t); };
  const double u = smooth(p.x() - fx), v = smooth(p.y() - fy), w = smooth(p.z() - fz);
  double c[2][2][2];
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j)
      for (int k = 0; k < 2; ++k) c[i][j][k] = lattice_value(ix + i, iy + j, iz + k);
  auto lerp = [](double a, double b, double t) { return a + (b - a) * t; };
  const double x00 = lerp(c[0][0][0], c[1][0][0], u), x10 = lerp(c[0][1][0], c[1][1][0], u);
  const double x01 = lerp(c[0][0][1], c[1][0][1], u), x11 = lerp(c[0][1][1], c[1][1][1], u);
  return lerp(lerp(x00, x10, v), lerp(x01, x11, v), w);
}

Vec3 mix(const Vec3& a, const Vec3& b, double t) { return a + (b - a) * t; }

Vec3 albedo(const SurfaceTexture& t, const Vec3& p) {
  Vec3 c = t.colour_rgb;
  const double half = 0.5 * t.period_m;
  switch (t.pattern) {
    case Pattern::kPlain:
      break;
    case Pattern::kStripes: {
      const double f = p.z() / t.period_m - std::floor(p.z() / t.period_m);
      if (f >= 0.5) c = t.second_rgb;
      break;
    }
    case Pattern::kChecks: {
      const auto cell = static_cast<std::int64_t>(std::floor(p.x() / half) + std::floor(p.y() / half) +
                                                  std::floor(p.z() / half));
      if ((cell & 1) != 0) c = t.second_rgb;
      break;
    }
    case Pattern::kStreaks: {
      const Vec3 q(p.x() / (0.15 * t.period_m), p.y() / (0.15 * t.period_m), p.z() / t.period_m);
      c = mix(t.colour_rgb, t.second_rgb, value_noise(q));
      break;
    }
    case Pattern::kSole:
      if (p.z() < t.band_z_m) c = t.second_rgb;
      break;
  }
  if (t.grain > 0) c *= 1.0 + t.grain * (2.0 * value_noise(p / t.grain_scale_m) - 1.0);
  return c.cwiseMax(0.0).cwiseMin(1.0);
}

void take_sphere(const Vec3& origin, const Vec3& direction, const Vec3& centre, double radius, RayInterval& out) {
  const Vec3 oc = origin - centre;
  const double b = oc.dot(direction);
  const double c = oc.squaredNorm() - radius * radius;
  const double h = b * b - c;
  if (h < 0) return;
  const double s = std::sqrt(h);
  const double t0 = -b - s, t1 = -b + s;
  if (t0 < out.entry) {
    out.entry = t0;
    out.entry_normal = (oc + t0 * direction) / radius;
  }
  out.exit = std::max(out.exit, t1);
}

}  // namespace

// ------------------------------------------------------------ intersections

RayInterval intersect_sphere(const Vec3& origin, const Vec3& direction, const Vec3& centre, double radius) {
  RayInterval out;
  take_sphere(origin, direction, centre, radius, out);
  return out;
}

RayInterval intersect_round_cone(const Vec3& origin, const Vec3& direction, const Vec3& a, const Vec3& b,
                                 double radius_a, double radius_b) {
  const Vec3 w = b - a;
  const double len = w.norm();
  // One sphere inside the other: the hull is the larger sphere.
  if (len <= std::abs(radius_a - radius_b) + 1e-12)
    return radius_a >= radius_b ? intersect_sphere(origin, direction, a, radius_a)
                                : intersect_sphere(origin, direction, b, radius_b);
  RayInterval out;
  take_sphere(origin, direction, a, radius_a, out);
  take_sphere(origin, direction, b, radius_b, out);
  // The tangent band: y sinφ + ρ cosφ = r_a (see the header), squared:
  // cos²φ |q(t)|² = (r_a − y(t) sinφ)², kept where r_a − y sinφ ≥ 0 (ρ ≥ 0)
  // and y lies between the two tangent circles.
  const Vec3 u = w / len;
  const double sin_phi = (radius_a - radius_b) / len;
  const double cos2 = 1.0 - sin_phi * sin_phi;
  const Vec3 p0 = origin - a;
  const double y0 = p0.dot(u), dy = direction.dot(u);
  const Vec3 q0 = p0 - y0 * u, dq = direction - dy * u;
  const double c0 = radius_a - y0 * sin_phi, e = dy * sin_phi;
  const double qa = cos2 * dq.squaredNorm() - e * e;
  const double qb = 2.0 * (cos2 * q0.dot(dq) + c0 * e);
  const double qc = cos2 * q0.squaredNorm() - c0 * c0;
  double t[2];
  const int n = solve_quadratic(qa, qb, qc, t[0], t[1]);
  const double y_lo = radius_a * sin_phi, y_hi = len + radius_b * sin_phi;
  const double cos_phi = std::sqrt(cos2);
  for (int i = 0; i < n; ++i) {
    if (c0 - t[i] * e < 0) continue;  // the other nappe
    const double y = y0 + t[i] * dy;
    if (y < y_lo || y > y_hi) continue;
    if (t[i] < out.entry) {
      const Vec3 q = q0 + t[i] * dq;
      const double rho = q.norm();
      out.entry = t[i];
      out.entry_normal = rho > 1e-12 ? (sin_phi * u + cos_phi * q / rho).normalized() : Vec3(-direction);
    }
    out.exit = std::max(out.exit, t[i]);
  }
  return out;
}

RayInterval intersect_ellipsoid(const Vec3& origin, const Vec3& direction, const Vec3& centre, const Mat3& axes,
                                const Vec3& semi_axes) {
  RayInterval out;
  const Vec3 ol = axes.transpose() * (origin - centre), dl = axes.transpose() * direction;
  const Vec3 os = ol.cwiseQuotient(semi_axes), ds = dl.cwiseQuotient(semi_axes);
  double t0, t1;
  if (solve_quadratic(ds.squaredNorm(), 2.0 * os.dot(ds), os.squaredNorm() - 1.0, t0, t1) == 0) return out;
  out.entry = t0;
  out.exit = t1;
  const Vec3 pl = ol + t0 * dl;
  out.entry_normal = (axes * pl.cwiseQuotient(semi_axes.cwiseProduct(semi_axes))).normalized();
  return out;
}

RayInterval intersect(const PosedPrimitive& p, const Vec3& origin, const Vec3& direction) {
  return p.kind == SurfaceKind::kRoundCone
             ? intersect_round_cone(origin, direction, p.a, p.b, p.radius_a, p.radius_b)
             : intersect_ellipsoid(origin, direction, p.a, p.axes, p.semi_axes);
}

// -------------------------------------------------------------------- body

SurfaceShape random_surface_shape(Random& rng, const tracker::BodyShape& build) {
  SurfaceShape s;
  for (int j = 0; j < kNumJoints; ++j) {
    const auto k = static_cast<std::size_t>(j);
    s.radius_scale[k] = build.girth_scale[k] * rng.uniform(0.92, 1.08);
    s.taper[k] = rng.uniform(0.85, 1.10);
    s.extent_scale[k] = rng.uniform(0.93, 1.07);
    s.depth_scale[k] = rng.uniform(0.90, 1.10);
    s.width_scale[k] = rng.uniform(0.90, 1.10);
  }
  s.sleeve_fraction = rng.uniform(0.30, 0.60);
  return s;
}

SurfaceLook random_surface_look(Random& rng, const tracker::Appearance& colours) {
  auto colour = [&](Garment g) { return colours.colour_rgb[static_cast<std::size_t>(g)]; };
  SurfaceLook look;
  look.skin.colour_rgb = look.skin.second_rgb = colour(Garment::kSkin);
  look.skin.grain = 0.05;
  look.skin.grain_scale_m = 0.006;
  look.hair.pattern = Pattern::kStreaks;
  look.hair.colour_rgb = colour(Garment::kHair);
  look.hair.second_rgb = Vec3((colour(Garment::kHair) * 1.8).cwiseMin(1.0));
  look.hair.period_m = 0.03;
  look.hair.grain = 0.10;
  look.hair.grain_scale_m = 0.003;
  // Shirt: stripes or checks in the subject's colour and a lighter or darker
  // partner (whichever contrasts more).
  const Vec3 shirt = colour(Garment::kShirt);
  const double luma = 0.3 * shirt.x() + 0.59 * shirt.y() + 0.11 * shirt.z();
  look.shirt.pattern = rng.uniform() < 0.5 ? Pattern::kStripes : Pattern::kChecks;
  look.shirt.colour_rgb = shirt;
  look.shirt.second_rgb = luma > 0.5 ? mix(shirt, Vec3(0.08, 0.08, 0.10), 0.55) : mix(shirt, Vec3(0.95, 0.95, 0.92), 0.5);
  look.shirt.period_m = rng.uniform(0.03, 0.07);
  look.shirt.grain = 0.06;
  const Vec3 trousers = colour(Garment::kTrousers);
  look.trousers.pattern = rng.uniform() < 0.5 ? Pattern::kChecks : Pattern::kStreaks;
  look.trousers.colour_rgb = trousers;
  look.trousers.second_rgb = look.trousers.pattern == Pattern::kChecks ? Vec3((trousers * 1.45).cwiseMin(1.0))
                                                                        : Vec3(trousers * 0.65);
  look.trousers.period_m = rng.uniform(0.035, 0.06);
  look.trousers.grain = 0.08;
  look.shoes.pattern = Pattern::kSole;
  look.shoes.colour_rgb = colour(Garment::kShoes);
  look.shoes.second_rgb = Vec3(0.85, 0.84, 0.80);
  look.shoes.grain = 0.04;
  return look;
}

SurfaceBody::SurfaceBody(const tracker::BodyModel& skeleton, const SurfaceShape& shape, const SurfaceLook& look)
    : shape_(shape) {
  using J = Joint;
  const double h = skeleton.shape().height_m;  // the table below is in fractions of the height
  auto idx = [](J j) { return static_cast<std::size_t>(j); };
  auto texture_of = [&](Garment g) -> SurfaceTexture {
    switch (g) {
      case Garment::kHair: return look.hair;
      case Garment::kShirt: return look.shirt;
      case Garment::kTrousers: return look.trousers;
      case Garment::kShoes: return look.shoes;
      default: return look.skin;
    }
  };
  // A primitive of `kind` on joint j, anchored at a, dressed in garment g;
  // the caller sets its shape.
  auto add = [&](SurfaceKind kind, J j, Vec3 a, Garment g) -> SurfacePrimitive& {
    SurfacePrimitive& p = primitives_.emplace_back();
    p.kind = kind;
    p.joint = j;
    p.a_m = a;
    p.garment = g;
    p.texture = texture_of(g);
    return p;
  };
  auto cone = [&](J j, Vec3 a, double ra, Vec3 b, double rb, Garment g) {
    SurfacePrimitive& p = add(SurfaceKind::kRoundCone, j, a, g);
    p.b_m = b;
    p.radius_a_m = ra;
    p.radius_b_m = rb;
  };
  auto ellipsoid = [&](J j, Vec3 c, Vec3 semi, Garment g) {
    add(SurfaceKind::kEllipsoid, j, c, g).semi_axes_m = semi;
  };
  auto bone = [&](J child) { return skeleton.rest_offset(child); };
  const auto& sh = shape_;

  // Head: skull, face and jaw, nose, ears, hair over the top and back.
  {
    const double e = sh.extent_scale[idx(J::kHead)] * h;
    ellipsoid(J::kHead, Vec3(-0.005, 0, 0.012) * e, Vec3(0.056, 0.044, 0.062) * e, Garment::kSkin);
    ellipsoid(J::kHead, Vec3(0.022, 0, -0.025) * e, Vec3(0.035, 0.034, 0.040) * e, Garment::kSkin);
    ellipsoid(J::kHead, Vec3(0.056, 0, -0.005) * e, Vec3(0.010, 0.006, 0.012) * e, Garment::kSkin);
    for (double side : {-1.0, 1.0})
      ellipsoid(J::kHead, Vec3(-0.004, side * 0.045, -0.005) * e, Vec3(0.010, 0.006, 0.016) * e, Garment::kSkin);
    ellipsoid(J::kHead, Vec3(-0.014, 0, 0.022) * e, Vec3(0.057, 0.047, 0.057) * e, Garment::kHair);
  }
  // Neck (up from the neck joint towards the jaw) and the shirt's collar.
  {
    const double r = sh.radius_scale[idx(J::kNeck)] * h, e = sh.extent_scale[idx(J::kNeck)] * h;
    cone(J::kNeck, Vec3(-0.002 * h, 0, -0.010 * h), 0.031 * r, Vec3(0.010 * h, 0, 0.030 * e),
         0.029 * r * sh.taper[idx(J::kNeck)], Garment::kSkin);
    cone(J::kNeck, Vec3(-0.004 * h, 0, -0.014 * h), 0.036 * r, Vec3(-0.001 * h, 0, 0.004 * h), 0.034 * r,
         Garment::kShirt);
  }
  // Chest: a flattened thorax, pectorals, the back over the shoulder blades,
  // and a cone from the base of the neck out to each shoulder joint.
  {
    const std::size_t k = idx(J::kSpineUpper);
    const double r = sh.radius_scale[k] * h, e = sh.extent_scale[k] * h;
    const double dx = sh.depth_scale[k], wy = sh.width_scale[k];
    ellipsoid(J::kSpineUpper, Vec3(0.005 * r, 0, 0.005 * h), Vec3(0.065 * dx * r, 0.095 * wy * r, 0.070 * e),
              Garment::kShirt);
    ellipsoid(J::kSpineUpper, Vec3(-0.030 * r, 0, 0.025 * h), Vec3(0.040 * dx * r, 0.080 * wy * r, 0.050 * e),
              Garment::kShirt);
    for (double side : {-1.0, 1.0}) {
      ellipsoid(J::kSpineUpper, Vec3(0.040 * r, side * 0.045 * wy * r, 0.012 * h),
                Vec3(0.030 * dx * r, 0.040 * wy * r, 0.035 * e), Garment::kShirt);
      const Vec3 shoulder = bone(side < 0 ? J::kRightShoulder : J::kLeftShoulder);
      cone(J::kSpineUpper, Vec3(-0.006 * h, side * 0.035 * h, 0.050 * h), 0.030 * r,
           Vec3(shoulder.x() - 0.002 * h, shoulder.y() * 0.9, shoulder.z() - 0.003 * h), 0.034 * r, Garment::kShirt);
    }
  }
  // Abdomen and pelvis (with the seat).
  {
    const std::size_t k = idx(J::kSpineLower);
    const double r = sh.radius_scale[k] * h, e = sh.extent_scale[k] * h;
    ellipsoid(J::kSpineLower, Vec3(0.008 * r, 0, 0),
              Vec3(0.058 * sh.depth_scale[k] * r, 0.082 * sh.width_scale[k] * r, 0.072 * e), Garment::kShirt);
  }
  {
    const std::size_t k = idx(J::kPelvis);
    const double r = sh.radius_scale[k] * h, e = sh.extent_scale[k] * h;
    ellipsoid(J::kPelvis, Vec3(-0.005 * r, 0, -0.025 * h),
              Vec3(0.062 * sh.depth_scale[k] * r, 0.090 * sh.width_scale[k] * r, 0.058 * e), Garment::kTrousers);
    for (double side : {-1.0, 1.0})
      ellipsoid(J::kPelvis, Vec3(-0.035 * r, side * 0.045 * r, -0.045 * h), Vec3(0.035, 0.042, 0.045) * r,
                Garment::kTrousers);
  }
  // Limbs, each side on its own shape entries.
  for (bool right : {true, false}) {
    const double side = right ? -1.0 : 1.0;  // y of the subject's right is negative
    const J shoulder = right ? J::kRightShoulder : J::kLeftShoulder;
    const J elbow = right ? J::kRightElbow : J::kLeftElbow;
    const J wrist = right ? J::kRightWrist : J::kLeftWrist;
    const J hip = right ? J::kRightHip : J::kLeftHip;
    const J knee = right ? J::kRightKnee : J::kLeftKnee;
    const J ankle = right ? J::kRightAnkle : J::kLeftAnkle;
    {  // upper arm: the arm, a biceps, the short sleeve over its top
      const double r = sh.radius_scale[idx(shoulder)] * h;
      const Vec3 b = bone(elbow);
      cone(shoulder, Vec3::Zero(), 0.030 * r, b, 0.021 * r * sh.taper[idx(shoulder)], Garment::kSkin);
      ellipsoid(shoulder, 0.45 * b + Vec3(0.006 * r, 0, 0), Vec3(0.024 * r, 0.022 * r, 0.060 * h), Garment::kSkin);
      cone(shoulder, Vec3(0, 0, 0.004 * h), 0.033 * r, sh.sleeve_fraction * b, 0.031 * r, Garment::kShirt);
    }
    {  // forearm
      const double r = sh.radius_scale[idx(elbow)] * h;
      const Vec3 b = bone(wrist);
      cone(elbow, Vec3::Zero(), 0.022 * r, b, 0.016 * r * sh.taper[idx(elbow)], Garment::kSkin);
      ellipsoid(elbow, 0.3 * b + Vec3(0.004 * r, 0, 0), Vec3(0.020 * r, 0.023 * r, 0.050 * h), Garment::kSkin);
    }
    {  // hand (palm towards the thigh at rest: thin along y), fingers, thumb in front
      const double r = sh.radius_scale[idx(wrist)] * h, e = sh.extent_scale[idx(wrist)] * h;
      ellipsoid(wrist, Vec3(0.004 * h, 0, -0.045 * e), Vec3(0.022 * r, 0.011 * r, 0.038 * e), Garment::kSkin);
      cone(wrist, Vec3(0.004 * h, 0, -0.075 * e), 0.011 * r, Vec3(0.004 * h, 0, -0.102 * e),
           0.008 * r * sh.taper[idx(wrist)], Garment::kSkin);
      cone(wrist, Vec3(0.016 * h, -side * 0.004 * h, -0.020 * e), 0.007 * r,
           Vec3(0.026 * h, -side * 0.007 * h, -0.052 * e), 0.006 * r, Garment::kSkin);
    }
    {  // thigh and its front muscle
      const double r = sh.radius_scale[idx(hip)] * h;
      const Vec3 b = bone(knee);
      cone(hip, Vec3(0.004 * h, 0, 0), 0.050 * r, b, 0.032 * r * sh.taper[idx(hip)], Garment::kTrousers);
      ellipsoid(hip, 0.35 * b + Vec3(0.012 * r, 0, 0), Vec3(0.040 * r, 0.040 * r, 0.090 * h), Garment::kTrousers);
    }
    {  // shin and calf
      const double r = sh.radius_scale[idx(knee)] * h;
      const Vec3 b = bone(ankle);
      cone(knee, Vec3::Zero(), 0.034 * r, b, 0.021 * r * sh.taper[idx(knee)], Garment::kTrousers);
      ellipsoid(knee, 0.28 * b + Vec3(-0.012 * r, 0, 0), Vec3(0.032 * r, 0.030 * r, 0.070 * h), Garment::kTrousers);
    }
    {  // shoe (reaching past the toe label) and heel
      const double r = sh.radius_scale[idx(ankle)] * h, e = sh.extent_scale[idx(ankle)] * h;
      ellipsoid(ankle, Vec3(0.045 * e, 0, -0.024 * h), Vec3(0.085 * e, 0.031 * r, 0.021 * h), Garment::kShoes);
      cone(ankle, Vec3(-0.020 * h, 0, -0.018 * h), 0.022 * r, Vec3(0.020 * e, 0, -0.022 * h), 0.024 * r,
           Garment::kShoes);
      for (auto it = primitives_.end() - 2; it != primitives_.end(); ++it) it->texture.band_z_m = -0.034 * h;
    }
  }
}

PosedSurfaceBody SurfaceBody::pose(const std::array<Rigid3, kNumJoints>& world_from_joint, double grow_m) const {
  PosedSurfaceBody out;
  out.primitives.reserve(primitives_.size());
  for (const SurfacePrimitive& s : primitives_) {
    const Rigid3& w = world_from_joint[static_cast<std::size_t>(s.joint)];
    PosedPrimitive p;
    p.kind = s.kind;
    p.joint = static_cast<int>(s.joint);
    p.garment = s.garment;
    p.texture = s.texture;
    p.joint_from_world = w.inverse();
    p.a = w * s.a_m;
    if (s.kind == SurfaceKind::kRoundCone) {
      p.b = w * s.b_m;
      p.radius_a = std::max(s.radius_a_m + grow_m, kMinRadiusM);
      p.radius_b = std::max(s.radius_b_m + grow_m, kMinRadiusM);
      p.bound_centre = 0.5 * (p.a + p.b);
      p.bound_radius = 0.5 * (p.b - p.a).norm() + std::max(p.radius_a, p.radius_b);
    } else {
      p.b = p.a;
      p.axes = w.rotation_matrix();
      p.semi_axes = (s.semi_axes_m.array() + grow_m).max(kMinRadiusM).matrix();
      p.bound_centre = p.a;
      p.bound_radius = p.semi_axes.maxCoeff();
    }
    out.primitives.push_back(p);
  }
  return out;
}

// --------------------------------------------------------------- occlusion

std::array<bool, kNumJoints> label_own_joints(Label label) {
  std::array<bool, kNumJoints> own{};
  const int j = kLabelJoint[static_cast<std::size_t>(label)];
  own[static_cast<std::size_t>(j)] = true;
  const int parent = kJointParent[static_cast<std::size_t>(j)];
  if (parent >= 0 && label != Label::kHead) own[static_cast<std::size_t>(parent)] = true;
  return own;
}

bool segment_blocked(const PosedSurfaceBody& body, const Vec3& from, const Vec3& to,
                     const std::array<bool, kNumJoints>& ignore_joint) {
  const Vec3 d = to - from;
  const double len = d.norm();
  if (len <= 0) return false;
  const Vec3 dir = d / len;
  for (const PosedPrimitive& p : body.primitives) {
    if (ignore_joint[static_cast<std::size_t>(p.joint)]) continue;
    // Bounding sphere against the segment first (most primitives are far).
    const Vec3 m = p.bound_centre - from;
    const double s = std::clamp(m.dot(dir), 0.0, len);
    if ((m - s * dir).squaredNorm() > p.bound_radius * p.bound_radius) continue;
    const RayInterval r = intersect(p, from, dir);
    if (r.hit() && r.entry < len && r.exit > 0) return true;
  }
  return false;
}

int surface_label_visibility(const PosedSurfaceBody& body, const Vec3& camera_centre, const Vec3& label_point,
                             Label label) {
  return segment_blocked(body, camera_centre, label_point, label_own_joints(label)) ? 1 : 2;
}

// ---------------------------------------------------------------- renderer

Vec3 surface_colour(const PosedPrimitive& p, const Vec3& point_world, const Vec3& normal_world) {
  const Vec3 base = albedo(p.texture, p.joint_from_world * point_world);
  const double lambert = std::max(0.0, normal_world.dot(light_direction()));
  return base * (kAmbient + (1.0 - kAmbient) * lambert);
}

void render_surface_into(const PosedSurfaceBody& body, const tracker::RayTable& rays, const Rigid3& cam_from_world,
                         const SurfaceRenderOptions& options, tracker::RenderResult& out) {
  const int w = rays.width(), hgt = rays.height(), k = rays.supersample();
  out.alpha.create(hgt, w, CV_32F);
  out.premultiplied_bgr.create(hgt, w, CV_32FC3);
  out.garment_id.create(hgt, w, CV_8U);
  rays.valid_mask().copyTo(out.valid);
  out.alpha.setTo(0);
  out.premultiplied_bgr.setTo(cv::Scalar(0, 0, 0));
  out.garment_id.setTo(0);
  out.colour_bgr8.release();
  out.gaussian_id.release();

  const Rigid3 world_from_cam = cam_from_world.inverse();
  const Mat3 r_wc = world_from_cam.rotation_matrix();
  const Vec3 origin = world_from_cam.translation;
  // Each primitive's bounding sphere as a cone of directions from the camera,
  // and the distance below which no ray can meet it (sorting key).
  struct Bound {
    Vec3 axis;
    double cos_a = -1, sin_a = 0;
    bool all = false;
    double near = 0;
  };
  const auto& prims = body.primitives;
  std::vector<Bound> bounds(prims.size());
  for (std::size_t i = 0; i < prims.size(); ++i) {
    const Vec3 c = cam_from_world * prims[i].bound_centre;
    const double dist = c.norm(), rad = prims[i].bound_radius;
    Bound& b = bounds[i];
    b.near = std::max(0.0, dist - rad);
    if (dist <= rad) {
      b.all = true;
      continue;
    }
    b.axis = c / dist;
    b.sin_a = rad / dist;
    b.cos_a = std::sqrt(1.0 - b.sin_a * b.sin_a);
  }

  const int tiles = rays.tiles_x() * rays.tiles_y();
  std::atomic<int> next_tile{0};
  std::atomic<std::int64_t> rays_tested{0}, pairs_tested{0};
  auto worker = [&] {
    std::vector<int> cand;
    std::int64_t my_rays = 0, my_pairs = 0;
    for (int t = next_tile++; t < tiles; t = next_tile++) {
      const int tx = t % rays.tiles_x(), ty = t / rays.tiles_x();
      const tracker::RayTable::TileCone& tc = rays.tile_cone(tx, ty);
      if (tc.empty) continue;
      cand.clear();
      for (std::size_t i = 0; i < prims.size(); ++i) {
        const Bound& b = bounds[i];
        // Cones meet when the angle between their axes is at most the sum of
        // the half-angles: cos(angle) ≥ cos(α_t + α_p).
        if (b.all || tc.axis.dot(b.axis) >= tc.cos_half * b.cos_a - tc.sin_half * b.sin_a)
          cand.push_back(static_cast<int>(i));
      }
      if (cand.empty()) continue;
      std::sort(cand.begin(), cand.end(), [&](int a, int b) { return bounds[a].near < bounds[b].near; });
      const int u0 = tx * tracker::RayTable::kTile, v0 = ty * tracker::RayTable::kTile;
      const int u1 = std::min(u0 + tracker::RayTable::kTile, w), v1 = std::min(v0 + tracker::RayTable::kTile, hgt);
      for (int v = v0; v < v1; ++v) {
        float* alpha_row = out.alpha.ptr<float>(v);
        auto* pm_row = out.premultiplied_bgr.ptr<cv::Vec3f>(v);
        std::uint8_t* id_row = out.garment_id.ptr<std::uint8_t>(v);
        for (int u = u0; u < u1; ++u) {
          int hits = 0;
          Vec3 colour_sum = Vec3::Zero();
          std::array<int, tracker::kNumGarments> votes{};
          for (int j = 0; j < k; ++j)
            for (int i = 0; i < k; ++i) {
              if (!rays.valid(u, v, i, j)) continue;
              const Vec3 d = (r_wc * rays.ray(u, v, i, j).cast<double>()).normalized();
              ++my_rays;
              double best = std::numeric_limits<double>::infinity();
              int best_i = -1;
              Vec3 best_n = Vec3::Zero();
              for (int c : cand) {
                if (bounds[static_cast<std::size_t>(c)].near >= best) break;  // sorted: none nearer
                ++my_pairs;
                const RayInterval hit = intersect(prims[static_cast<std::size_t>(c)], origin, d);
                if (hit.hit() && hit.entry > 0 && hit.entry < best) {
                  best = hit.entry;
                  best_i = c;
                  best_n = hit.entry_normal;
                }
              }
              if (best_i < 0) continue;
              const PosedPrimitive& p = prims[static_cast<std::size_t>(best_i)];
              colour_sum += surface_colour(p, origin + best * d, best_n);
              ++votes[static_cast<std::size_t>(p.garment)];
              ++hits;
            }
          if (hits == 0) continue;
          const double n = static_cast<double>(k * k);
          alpha_row[u] = static_cast<float>(hits / n);
          pm_row[u] = cv::Vec3f(static_cast<float>(colour_sum.z() / n), static_cast<float>(colour_sum.y() / n),
                                static_cast<float>(colour_sum.x() / n));
          if (2 * hits >= k * k) {
            const auto top = std::max_element(votes.begin(), votes.end()) - votes.begin();
            id_row[u] = static_cast<std::uint8_t>(top);
          }
        }
      }
    }
    rays_tested += my_rays;
    pairs_tested += my_pairs;
  };
  int threads = options.num_threads > 0 ? options.num_threads : static_cast<int>(std::thread::hardware_concurrency());
  threads = std::clamp(threads, 1, 64);
  std::vector<std::thread> pool;
  for (int i = 1; i < threads; ++i) pool.emplace_back(worker);
  worker();
  for (auto& th : pool) th.join();
  out.rays_integrated = rays_tested;
  out.gaussian_ray_pairs = pairs_tested;
}

FisheyeFrame render_surface_fisheye_view(const PosedSurfaceBody& body, const CameraModel& camera,
                                         const Rigid3& cam_from_world, const ViewOptions& options,
                                         uint64_t noise_seed) {
  thread_local tracker::RenderResult layer;  // buffers reused view after view
  SurfaceRenderOptions so;
  so.num_threads = options.num_threads;
  render_surface_into(body, *tracker::cached_ray_table(camera, options.body_supersampling), cam_from_world, so, layer);
  return composite_fisheye_view(layer, camera, cam_from_world, options, noise_seed);
}

}  // namespace egocap::synth
