#pragma once
// A second body for synth's fisheye views, one the tracker does not share.
//
// Why: synth's default fisheye views, alpha/garment truth and label visibility
// all come from the tracker's own 91-Gaussian body (tracker/body_model.h), so
// a tracker and annotate's occlusion test (annotate/occlusion.h, a Gaussian
// body fitted to the mocap) are only ever tested on their own assumptions.
// This body is a different model of the same person: solid surfaces, exact
// ray casting, textured clothes, and a shape of its own per subject.
//
// What is shared with the tracker: only the skeleton. The joint frames come
// from tracker::BodyModel::joint_poses()/forward() of the subject's Gaussian
// body (the mocap, the rig mount and the labels are the same person's), the
// bone lengths are its rest offsets, and the labels are its labels. Every
// primitive, radius, extent, colour and pattern here is this file's own.
//
// Primitives (solids; the surface is their union):
//   round cone  the convex hull of two spheres (centre a, radius r_a) and
//               (b, r_b): a tapered capsule (a capsule when r_a = r_b); limbs,
//               neck, shoulders, fingers, heels.
//   ellipsoid   centre c and semi-axes (s_x, s_y, s_z) along the axes of its
//               joint's frame; skull, face, hair, thorax, abdomen, pelvis,
//               muscles, palms, shoes. The torso is three flattened
//               ellipsoids plus shoulder cones, not a sum of spheres.
// Ray intersection is exact (closed form): a sphere and an ellipsoid are one
// quadratic; a round cone is its two spheres plus the tangent cone band
//   y sinφ + ρ cosφ = r_a,  y ∈ [r_a sinφ, L + r_b sinφ],  sinφ = (r_a − r_b)/L,
// (y along a→b, ρ the distance from the axis, L = |b − a|), one quadratic in
// the ray parameter. The hull is convex, so its entry is the smallest and its
// exit the largest of the candidate points that lie on its boundary (band
// roots with y in range, sphere entries and exits): no case analysis.
//
// Frames and units: metres, radians. A primitive attached to joint j is given
// in j's frame (tracker/body_model.h: x forward, y the subject's left, z up at
// rest; the frame moves with the segment below j — the upper arm with the
// shoulder, the hand with the wrist, the foot with the ankle; torso joints
// carry the chest, abdomen and pelvis). Posed primitives are in the world
// frame (z up). Textures are evaluated at the hit point in the joint's frame,
// so the patterns move with the cloth.
//
// Per-subject shape (SurfaceShape, drawn by random_surface_shape()): every
// segment has its own radius scale about the subject's build (the Gaussian
// body's girth_scale, so both bodies are the same person, not identical ones),
// its own taper (distal radius over proximal) and its own extent along the
// bone where the skeleton leaves it free (head size, neck length, hand and
// foot length, torso heights), and the torso ellipsoids their own depth and
// width; left and right are drawn independently.
//
// Textures (SurfaceTexture): shirt stripes or checks in two colours, trousers
// checks or woven noise, skin and hair grain, hair streaks, shoes with a light
// sole; a fabric/skin grain of value noise on top. Shading: albedo ×
// (kAmbient + (1 − kAmbient)·max(0, n·l)), l a fixed studio light from above.
//
// Occlusion of a label (truth visibility): the segment from the camera centre
// to the label point is blocked when it crosses a primitive NOT attached to
// the label's own segments — the label's joint and its parent (the head: the
// head only; hands and feet: hand/foot and forearm/shin), the rule of synth's
// Gaussian truth (synth/views.h label_own_segments()) — anywhere before the
// label (entry < distance and exit > 0). grow_m offsets every primitive by
// grow_m (round cones exactly: radii ± grow_m; ellipsoids approximately:
// semi-axes ± grow_m), for the ±1 cm stability of a label's class.
//
// Measured (scripts/measure_surface_visibility.sh: 48 walk frames at
// 1280×1024, the demo's pipeline ingest -> track-rig -> annotate with its 15 mm
// mocap noise, every record incl. the mirrored ones, labels inside the lens):
// annotate agrees with this body's occlusion test on 92.2 / 87.9 / 91.3 % of
// the labels for seeds 1 / 2 / 3 (girth fitted 0.968 / 0.910 / 0.920), on 94.7
// / 91.1 / 92.8 % of those whose class survives ±1 cm of every occluder, and
// without the girth fit on 89.5 / 81.6 / 88.2 % (stable 91.6 / 83.9 / 89.4 %).
// On the Gaussian body it shares (the same sessions with --body gaussians)
// annotate agrees on 94.6 / 95.4 / 93.2 %. The misses are systematic and
// nearly all "annotate occluded, surface visible": each camera's own-side hip
// (18-32 of 48 frames), the left knee in the left camera, the far side's
// elbow and wrist past the torso — the Gaussian torso's 50 % edge lies outside
// these solids (its silhouette is ≈ 15 % larger, IoU 0.85), so the Gaussian
// truth calls both hips and the neck hidden in every frame, this body neither.
//
// Cost: a 1280×1024 fisheye view casts ~1.3 M rays; primitives are culled per
// 16×16 tile (tracker::RayTable's tile cones against each primitive's bounding
// sphere cone; within a tile, primitives nearest first, stopping at the first
// bound beyond the nearest hit), tiles are shared by std::threads; the image
// does not depend on the thread count. bench_synth BM_SurfaceFisheyeView1280:
// 160-210 ms wall, 160 ms process CPU per view with the green studio, blur and
// noise (the Gaussian body's BM_FisheyeView1280: 420 ms, 400 ms CPU), 2 loaded cores.

#include <array>
#include <cstdint>
#include <limits>
#include <vector>

#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/geometry.h"
#include "core/random.h"
#include "core/skeleton.h"
#include "tracker/body_model.h"
#include "tracker/render.h"
#include "synth/views.h"

namespace egocap::synth {

enum class SurfaceKind : std::uint8_t { kRoundCone = 0, kEllipsoid = 1 };

/// Procedural patterns, evaluated at the hit point in the joint's frame (metres).
enum class Pattern : std::uint8_t {
  kPlain = 0,
  kStripes,  ///< bands across the joint frame's z: colour / second every period_m / 2
  kChecks,   ///< 3-D checker of cell period_m / 2 (a check pattern on any surface)
  kStreaks,  ///< noise stretched along z (hair, woven cloth): colour ↔ second
  kSole,     ///< second colour below z = band_z_m in the joint frame (shoe soles)
};

struct SurfaceTexture {
  Pattern pattern = Pattern::kPlain;
  Vec3 colour_rgb = Vec3(0.5, 0.5, 0.5);  ///< display RGB in [0, 1]
  Vec3 second_rgb = Vec3(0.5, 0.5, 0.5);  ///< the pattern's other colour
  double period_m = 0.05;                 ///< stripes / checks / streak scale
  double band_z_m = 0.0;                  ///< kSole: sole below this z
  double grain = 0.05;                    ///< relative brightness grain (value noise), 0 = none
  double grain_scale_m = 0.008;           ///< grain cell size
};

/// One solid, in its joint's frame (see top).
struct SurfacePrimitive {
  SurfaceKind kind = SurfaceKind::kRoundCone;
  Joint joint = Joint::kHead;
  Vec3 a_m = Vec3::Zero();          ///< round cone: first sphere centre; ellipsoid: centre
  Vec3 b_m = Vec3::Zero();          ///< round cone: second sphere centre
  double radius_a_m = 0, radius_b_m = 0;  ///< round cone radii at a and b
  Vec3 semi_axes_m = Vec3::Zero();  ///< ellipsoid semi-axes along the joint frame's x, y, z
  tracker::Garment garment = tracker::Garment::kSkin;
  SurfaceTexture texture;
};

/// A primitive after forward kinematics, world frame.
struct PosedPrimitive {
  SurfaceKind kind = SurfaceKind::kRoundCone;
  int joint = 0;                    ///< core Joint index
  tracker::Garment garment = tracker::Garment::kSkin;
  Vec3 a = Vec3::Zero(), b = Vec3::Zero();  ///< round cone sphere centres / ellipsoid centre (a)
  double radius_a = 0, radius_b = 0;
  Mat3 axes = Mat3::Identity();     ///< ellipsoid: columns = its semi-axis directions (the joint's axes)
  Vec3 semi_axes = Vec3::Zero();
  Vec3 bound_centre = Vec3::Zero(); ///< bounding sphere (culling)
  double bound_radius = 0;
  Rigid3 joint_from_world;          ///< texture coordinates
  SurfaceTexture texture;
};

struct PosedSurfaceBody {
  std::vector<PosedPrimitive> primitives;
};

/// The part of a ray inside a solid: o + t·d, t ∈ [entry, exit] (d unit);
/// entry_normal is the outward unit normal at the entry point.
struct RayInterval {
  double entry = std::numeric_limits<double>::infinity();
  double exit = -std::numeric_limits<double>::infinity();
  Vec3 entry_normal = Vec3::Zero();
  bool hit() const { return entry <= exit; }
};

/// Exact intersections (any frame; `direction` unit).
RayInterval intersect_sphere(const Vec3& origin, const Vec3& direction, const Vec3& centre, double radius);
RayInterval intersect_round_cone(const Vec3& origin, const Vec3& direction, const Vec3& a, const Vec3& b,
                                 double radius_a, double radius_b);
/// Ellipsoid with semi-axes along the columns of `axes` (orthonormal).
RayInterval intersect_ellipsoid(const Vec3& origin, const Vec3& direction, const Vec3& centre, const Mat3& axes,
                                const Vec3& semi_axes);
RayInterval intersect(const PosedPrimitive& p, const Vec3& origin, const Vec3& direction);

/// Per-subject shape (see top). Index = core Joint of the segment.
struct SurfaceShape {
  std::array<double, kNumJoints> radius_scale;  ///< multiplies radii and offsets across the bone
  std::array<double, kNumJoints> taper;         ///< multiplies limb radii at the distal end
  std::array<double, kNumJoints> extent_scale;  ///< lengths the skeleton leaves free (head, neck, hand, foot, torso heights)
  std::array<double, kNumJoints> depth_scale;   ///< torso ellipsoids: front–back semi-axis
  std::array<double, kNumJoints> width_scale;   ///< torso ellipsoids: left–right semi-axis
  double sleeve_fraction = 0.45;                ///< short sleeve: fraction of the upper arm it covers
  SurfaceShape() {
    radius_scale.fill(1.0);
    taper.fill(1.0);
    extent_scale.fill(1.0);
    depth_scale.fill(1.0);
    width_scale.fill(1.0);
  }
};

/// Per-subject clothing (see top). Base colours normally the Gaussian subject's
/// Appearance (the same clothes), patterns and second colours drawn per subject.
struct SurfaceLook {
  SurfaceTexture skin, hair, shirt, trousers, shoes;
};

/// A shape drawn about a subject's build (Gaussian body girths): radius scales
/// girth_j × U(0.92, 1.08), tapers U(0.85, 1.1), extents U(0.93, 1.07), torso
/// depth and width U(0.9, 1.1), sleeve U(0.3, 0.6); every segment independently.
SurfaceShape random_surface_shape(Random& rng, const tracker::BodyShape& build);
/// Clothing over the subject's colours: shirt stripes or checks (period 3–7 cm),
/// trousers checks or woven streaks, skin/hair grain, shoes with a light sole.
SurfaceLook random_surface_look(Random& rng, const tracker::Appearance& colours);

class SurfaceBody {
 public:
  /// The surface of a subject whose skeleton (bone lengths, height) is `skeleton`'s.
  SurfaceBody(const tracker::BodyModel& skeleton, const SurfaceShape& shape = SurfaceShape(),
              const SurfaceLook& look = SurfaceLook());

  const std::vector<SurfacePrimitive>& primitives() const { return primitives_; }
  const SurfaceShape& shape() const { return shape_; }

  /// The primitives posed with the skeleton's joint frames (BodyModel::joint_poses
  /// or PosedBody::world_from_joint), every one offset by grow_m (may be negative;
  /// radii and semi-axes never below 2 mm).
  PosedSurfaceBody pose(const std::array<Rigid3, kNumJoints>& world_from_joint, double grow_m = 0.0) const;

 private:
  SurfaceShape shape_;
  std::vector<SurfacePrimitive> primitives_;
};

/// Joints whose primitives are a label's own segments (the rule of
/// label_own_segments() in synth/views.h, per joint).
std::array<bool, kNumJoints> label_own_joints(Label label);

/// True when the segment from `from` to `to` (world) crosses a primitive whose
/// joint is not flagged in `ignore_joint`, anywhere strictly between them.
bool segment_blocked(const PosedSurfaceBody& body, const Vec3& from, const Vec3& to,
                     const std::array<bool, kNumJoints>& ignore_joint);

/// COCO visibility of a label point seen from a camera centre (world): 1 when
/// another segment hides it (segment_blocked with label_own_joints), else 2.
/// (0, outside the lens, is the caller's: it needs the camera model.)
int surface_label_visibility(const PosedSurfaceBody& body, const Vec3& camera_centre, const Vec3& label_point,
                             Label label);

struct SurfaceRenderOptions {
  int num_threads = 0;  ///< 0 = all cores
};

/// The body layer of one view, in tracker::RenderResult's images (so synth's
/// fisheye compositing takes it as it takes the Gaussian renderer's):
/// premultiplied_bgr (CV_32FC3, shaded albedo × coverage), alpha (CV_32F, the
/// fraction of a pixel's rays that hit the body: 0 or 1 without supersampling),
/// garment_id (CV_8U, the most frequent garment among the hits where alpha ≥
/// 0.5), valid (CV_8U, the ray table's mask); colour_bgr8 and gaussian_id are
/// left empty. rays_integrated counts rays tested against at least one
/// primitive, gaussian_ray_pairs the ray–primitive tests.
void render_surface_into(const PosedSurfaceBody& body, const tracker::RayTable& rays, const Rigid3& cam_from_world,
                         const SurfaceRenderOptions& options, tracker::RenderResult& out);

/// A fisheye view of the surface body over synth's green studio (views.h
/// composite_fisheye_view: same background, blur and noise as the Gaussian
/// body's view). The body is cast with options.body_supersampling² rays per
/// pixel and options.num_threads threads.
FisheyeFrame render_surface_fisheye_view(const PosedSurfaceBody& body, const CameraModel& camera,
                                         const Rigid3& cam_from_world, const ViewOptions& options,
                                         uint64_t noise_seed);

/// Shaded albedo (display RGB) of a primitive at a world point with outward normal n (world).
Vec3 surface_colour(const PosedPrimitive& p, const Vec3& point_world, const Vec3& normal_world);

}  // namespace egocap::synth
