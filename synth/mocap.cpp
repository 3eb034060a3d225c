#include "synth/mocap.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "core/camera_io.h"
#include "core/error.h"
#include "core/random.h"

namespace egocap::synth {
namespace {

using tracker::BodyModel;

/// One node of the exported hierarchy.
struct Node {
  std::string name;
  int parent;          ///< node index, -1 for the root
  bool end_site;
  Joint anchor;        ///< body joint whose frame carries the node's position
  Vec3 local_m;        ///< position in the anchor's frame
  Joint rotation;      ///< body joint whose world rotation the node's rotation follows
  int aim_child = -1;  ///< child the noisy export re-aims at
};

std::vector<Node> make_nodes(const BodyModel& body) {
  std::vector<Node> n;
  auto add = [&](const std::string& name, int parent, Joint anchor, Vec3 local, Joint rot, bool end = false) {
    n.push_back({name, parent, end, anchor, local, rot, -1});
    return static_cast<int>(n.size()) - 1;
  };
  const Vec3 z = Vec3::Zero();
  const int hips = add("Hips", -1, Joint::kPelvis, z, Joint::kPelvis);
  const int spine = add("Spine", hips, Joint::kPelvis, z, Joint::kSpineLower);
  const int spine1 = add("Spine1", spine, Joint::kSpineLower, z, Joint::kSpineUpper);
  const int spine2 = add("Spine2", spine1, Joint::kSpineUpper, z, Joint::kNeck);
  const int neck = add("Neck", spine2, Joint::kNeck, z, Joint::kHead);
  // The Head joint sits at the base of the skull and its End Site on top: the
  // body's head label (the head centre) is halfway between them (the Captury
  // mapping of annotate takes exactly that midpoint).
  const double h = body.shape().height_m;
  const int head = add("Head", neck, Joint::kHead, Vec3(0, 0, -0.035 * h), Joint::kHead);
  add("Head.end", head, Joint::kHead, Vec3(0, 0, 0.035 * h), Joint::kHead, true);
  struct Side {
    const char* prefix;
    Joint shoulder, elbow, wrist, hip, knee, ankle;
    Label hand, foot;
  };
  const Side sides[2] = {
      {"Left", Joint::kLeftShoulder, Joint::kLeftElbow, Joint::kLeftWrist, Joint::kLeftHip, Joint::kLeftKnee,
       Joint::kLeftAnkle, Label::kLeftHand, Label::kLeftFoot},
      {"Right", Joint::kRightShoulder, Joint::kRightElbow, Joint::kRightWrist, Joint::kRightHip,
       Joint::kRightKnee, Joint::kRightAnkle, Label::kRightHand, Label::kRightFoot}};
  for (const Side& s : sides) {
    const std::string p = s.prefix;
    const int clav = add(p + "Shoulder", spine1, Joint::kSpineUpper, 0.25 * body.rest_offset(s.shoulder),
                         Joint::kSpineUpper);
    const int arm = add(p + "Arm", clav, s.shoulder, z, s.shoulder);
    const int fore = add(p + "ForeArm", arm, s.elbow, z, s.elbow);
    const int hand = add(p + "Hand", fore, s.wrist, z, s.wrist);
    add(p + "Hand.end", hand, s.wrist, body.label_offset(s.hand), s.wrist, true);
  }
  for (const Side& s : sides) {
    const std::string p = s.prefix;
    const int up = add(p + "UpLeg", hips, s.hip, z, s.hip);
    const int leg = add(p + "Leg", up, s.knee, z, s.knee);
    const int foot = add(p + "Foot", leg, s.ankle, z, s.ankle);
    const Vec3 toe = body.label_offset(s.foot);
    const int toebase = add(p + "ToeBase", foot, s.ankle, toe, s.ankle);
    add(p + "ToeBase.end", toebase, s.ankle, toe + Vec3(0.025 * h, 0, 0), s.ankle, true);
  }
  // Aim targets: the first child with a non-zero offset.
  for (int i = 0; i < static_cast<int>(n.size()); ++i) {
    if (n[i].parent < 0) continue;
    Node& parent = n[n[i].parent];
    if (parent.aim_child < 0 && parent.parent >= 0) parent.aim_child = i;
  }
  return n;
}

/// Studio (z up) -> mocap (y up) axis permutation: x_m = y_w, y_m = z_w, z_m = x_w.
Mat3 mocap_from_world_axes() {
  Mat3 a;
  a << 0, 1, 0, 0, 0, 1, 1, 0, 0;
  return a;
}

/// Euler angles (radians) with R = R_c1 R_c2 R_c3 for the order "ZXY" or "XYZ".
Vec3 euler(const Mat3& r, const std::string& order) {
  if (order == "ZXY") {
    // R = Rz(a) Rx(b) Ry(c): R21 = sin b, R20 = -cos b sin c, R22 = cos b cos c,
    // R01 = -sin a cos b, R11 = cos a cos b.
    const double b = std::asin(std::clamp(r(2, 1), -1.0, 1.0));
    const double c = std::atan2(-r(2, 0), r(2, 2));
    const double a = std::atan2(-r(0, 1), r(1, 1));
    return Vec3(a, b, c);
  }
  // XYZ: R = Rx(a) Ry(b) Rz(c): R02 = sin b, R12 = -sin a cos b, R22 = cos a cos b,
  // R01 = -cos b sin c, R00 = cos b cos c.
  const double b = std::asin(std::clamp(r(0, 2), -1.0, 1.0));
  const double a = std::atan2(-r(1, 2), r(2, 2));
  const double c = std::atan2(-r(0, 1), r(0, 0));
  return Vec3(a, b, c);
}

std::string channel_names(const std::string& order) {
  std::string s;
  for (char c : order) s += fmt::format(" {}rotation", c);
  return s;
}

}  // namespace

const std::array<std::string, kNumLabels>& mocap_label_sources() {
  static const std::array<std::string, kNumLabels> names = {
      "Head",         "Neck",           "RightArm",  "RightForeArm", "RightHand", "RightHand.end",
      "LeftArm",      "LeftForeArm",    "LeftHand",  "LeftHand.end", "RightUpLeg", "RightLeg",
      "RightFoot",    "RightToeBase",   "LeftUpLeg", "LeftLeg",      "LeftFoot",  "LeftToeBase"};
  return names;
}

MocapExport export_mocap_bvh(const BodyModel& body, const Motion& motion, double video_duration_s,
                             const MocapOptions& o, uint64_t seed) {
  if (!(o.frame_rate_hz > 0) || !(o.metres_per_unit > 0))
    throw InputError("mocap: frame rate and unit must be positive");
  if (!(o.mocap_offset_s >= 0) || !std::isfinite(o.mocap_offset_s))
    throw InputError(fmt::format("mocap: mocap_offset_s must be >= 0 (t_mocap = t_video + offset; the mocap starts "
                                 "first), got {}", o.mocap_offset_s));
  if (o.rotation_order != "ZXY" && o.rotation_order != "XYZ")
    throw InputError("mocap: rotation order must be ZXY or XYZ, got " + o.rotation_order);
  if (o.noise_sigma_m < 0) throw InputError("mocap: noise sigma must be >= 0");
  if (!std::isfinite(o.world_yaw_deg) || !o.world_shift_m.allFinite())
    throw InputError("mocap: world_yaw_deg and world_shift_m must be finite");
  // The mocap world in the studio (studio axes): world = studio_from_mocap_world * x.
  const Rigid3 studio_from_mocap_world(Eigen::Quaterniond(Eigen::AngleAxisd(o.world_yaw_deg * kPi / 180.0, Vec3::UnitZ())),
                                       o.world_shift_m);
  const bool world_moved = o.world_yaw_deg != 0.0 || !o.world_shift_m.isZero(0.0);
  const std::vector<Node> nodes = make_nodes(body);
  const int n = static_cast<int>(nodes.size());
  const Mat3 a = mocap_from_world_axes();
  const double unit = 1.0 / o.metres_per_unit;

  auto node_positions = [&](const std::array<Rigid3, kNumJoints>& j) {
    std::vector<Vec3> p(n);
    for (int i = 0; i < n; ++i) p[i] = j[static_cast<int>(nodes[i].anchor)] * nodes[i].local_m;
    return p;
  };
  // Rest: every joint frame has the identity rotation, so offsets are world differences.
  const auto rest = body.joint_poses(Rigid3::identity(), tracker::Pose{});
  const std::vector<Vec3> rest_p = node_positions(rest);
  std::vector<Vec3> offset(n, Vec3::Zero());
  for (int i = 0; i < n; ++i)
    if (nodes[i].parent >= 0) offset[i] = rest_p[i] - rest_p[nodes[i].parent];

  // Hierarchy text.
  std::string text = "HIERARCHY\n";
  const std::string rot_channels = channel_names(o.rotation_order);
  std::vector<int> depth(n, 0);
  for (int i = 0; i < n; ++i) depth[i] = nodes[i].parent < 0 ? 0 : depth[nodes[i].parent] + 1;
  auto indent = [](int d) { return std::string(static_cast<size_t>(d) * 2, ' '); };
  for (int i = 0; i < n; ++i) {
    const Node& nd = nodes[i];
    const Vec3 off = a * offset[i] * unit;
    if (nd.end_site) {
      text += fmt::format("{}End Site\n{}{{\n{}  OFFSET {:.4f} {:.4f} {:.4f}\n{}}}\n", indent(depth[i]),
                          indent(depth[i]), indent(depth[i]), off.x(), off.y(), off.z(), indent(depth[i]));
    } else {
      text += fmt::format("{}{} {}\n{}{{\n{}  OFFSET {:.4f} {:.4f} {:.4f}\n", indent(depth[i]),
                          nd.parent < 0 ? "ROOT" : "JOINT", nd.name, indent(depth[i]), indent(depth[i]), off.x(),
                          off.y(), off.z());
      if (nd.parent < 0)
        text += fmt::format("{}  CHANNELS 6 Xposition Yposition Zposition{}\n", indent(depth[i]), rot_channels);
      else
        text += fmt::format("{}  CHANNELS 3{}\n", indent(depth[i]), rot_channels);
    }
    // Close the blocks of every node whose subtree ends here.
    const int next_depth = i + 1 < n ? depth[i + 1] : 0;
    int d = depth[i];
    if (!nd.end_site && next_depth <= d) text += indent(d) + "}\n";
    for (d = d - 1; d >= next_depth; --d) text += indent(d) + "}\n";
  }

  const double dt = 1.0 / o.frame_rate_hz;
  const int frames = static_cast<int>(std::ceil((video_duration_s + o.mocap_offset_s) * o.frame_rate_hz)) + 3;
  text += fmt::format("MOTION\nFrames: {}\nFrame Time: {:.8f}\n", frames, dt);
  for (int k = 0; k < frames; ++k) {
    const double t = k * dt - o.mocap_offset_s;  // video time of mocap frame k
    const MotionSample s = motion(t);
    // Every joint in the mocap's own world (still studio axes): BVH offsets
    // stay in their parents' frames, so a moved world changes only the root.
    const auto joints = body.joint_poses(
        world_moved ? Rigid3(studio_from_mocap_world.inverse() * s.world_from_head) : s.world_from_head, s.pose);
    const std::vector<Vec3> truth = node_positions(joints);
    Random rng = stream(seed, "mocap-noise", static_cast<uint64_t>(k));
    std::vector<Vec3> target(n);
    for (int i = 0; i < n; ++i)
      target[i] = truth[i] + o.noise_sigma_m * Vec3(rng.normal(), rng.normal(), rng.normal());
    std::vector<Vec3> pos(n);
    std::vector<Mat3> rot(n, Mat3::Identity());
    std::string line;
    for (int i = 0; i < n; ++i) {
      const Node& nd = nodes[i];
      pos[i] = nd.parent < 0 ? target[i] : Vec3(pos[nd.parent] + rot[nd.parent] * offset[i]);
      if (nd.end_site) continue;
      Mat3 q = joints[static_cast<int>(nd.rotation)].rotation_matrix();
      if (nd.aim_child >= 0 && o.noise_sigma_m > 0 && offset[nd.aim_child].norm() > 1e-6) {
        const Vec3 v = q * offset[nd.aim_child];
        const Vec3 d = target[nd.aim_child] - pos[i];
        q = Eigen::Quaterniond::FromTwoVectors(v, d).toRotationMatrix() * q;
      }
      rot[i] = q;
      const Mat3 local = nd.parent < 0 ? q : Mat3(rot[nd.parent].transpose() * q);
      const Vec3 e = euler(a * local * a.transpose(), o.rotation_order) * (180.0 / kPi);
      if (nd.parent < 0) {
        const Vec3 p = a * pos[i] * unit;
        line += fmt::format("{:.4f} {:.4f} {:.4f} ", p.x(), p.y(), p.z());
      }
      line += fmt::format("{:.6f} {:.6f} {:.6f} ", e.x(), e.y(), e.z());
    }
    line.back() = '\n';
    text += line;
  }

  MocapExport out;
  out.bvh_text = std::move(text);
  out.num_frames = frames;
  nlohmann::json labels = nlohmann::json::object();
  for (int l = 0; l < kNumLabels; ++l) labels[std::string(kLabelNames[l])] = {{"point", mocap_label_sources()[l]}};
  labels["head"] = {{"from", "Head"}, {"toward", "Head.end"}, {"fraction", 0.5}};
  out.truth = {
      {"format", "egocap-truth-mocap"},
      {"version", 1},
      {"frame_rate_hz", o.frame_rate_hz},
      {"num_frames", frames},
      {"mocap_offset_s", o.mocap_offset_s},
      {"time_convention", "t_mocap = t_video + mocap_offset_s (mocap frame k at t_mocap = k / frame_rate_hz); "
                          "pass mocap_offset_s to egocap annotate --mocap-offset"},
      {"units", o.units_name},
      {"metres_per_unit", o.metres_per_unit},
      {"up_axis", "y"},
      {"rotation_order", o.rotation_order},
      {"noise_sigma_m", o.noise_sigma_m},
      {"noise_model", "independent Gaussian per axis per joint per frame; bones re-aimed, lengths kept"},
      {"world_from_mocap", rigid_to_json(studio_from_mocap_world * Rigid3(Mat3(a.transpose()), Vec3::Zero()))},
      {"world_from_mocap_note", "world = world_from_mocap * (metres_per_unit * p_file)"},
      {"label_sources", labels},
      {"label_sources_note", "annotate mocap-mapping layout: a label is a node (point) or the point `fraction` of the way from one node toward another"}};
  return out;
}

}  // namespace egocap::synth
