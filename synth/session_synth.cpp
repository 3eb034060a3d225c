#include "synth/session_synth.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iterator>
#include <map>
#include <optional>
#include <string_view>

#include <fmt/format.h>
#include <opencv2/videoio.hpp>

#include "capture/calibrate_studio.h"
#include "capture/session.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/json_io.h"
#include "core/progress.h"
#include "synth/hand_eye_motion.h"
#include "core/random.h"
#include "synth/studio.h"

namespace egocap::synth {
namespace fs = std::filesystem;
using nlohmann::json;
using tracker::BodyModel;
using tracker::PosedBody;

namespace {

json vec_json(const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); }

/// One camera's frames: PNG files or an mp4 (VideoWriter opened on the first frame).
class ViewSink {
 public:
  ViewSink(fs::path root, std::string rel_dir, bool video, double fps)
      : root_(std::move(root)), rel_dir_(std::move(rel_dir)), video_(video), fps_(fps) {}
  void write(int frame, const cv::Mat& bgr8) {
    if (video_) {
      if (!writer_.isOpened()) {
        fs::create_directories((root_ / rel_dir_).parent_path());
        writer_.open((root_ / (rel_dir_ + ".mp4")).string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps_,
                     bgr8.size());
        if (!writer_.isOpened()) throw JobError("synth: cannot open a video writer for " + rel_dir_ + ".mp4");
      }
      writer_.write(bgr8);
      ++video_frames_;
    } else {
      write_image(root_ / rel_dir_ / fmt::format("{:06d}.png", frame), bgr8);
    }
  }
  /// Closes the view and returns where its frames are. A video is read back:
  /// cv::VideoWriter reports no write errors, so a full disk shows only as a
  /// file that does not open or holds fewer frames (JobError naming it).
  capture::ViewSource finish() {
    if (video_ && writer_.isOpened()) {
      writer_.release();
      const fs::path file = root_ / (rel_dir_ + ".mp4");
      cv::VideoCapture check(file.string());
      const int frames = check.isOpened() ? static_cast<int>(check.get(cv::CAP_PROP_FRAME_COUNT)) : -1;
      if (frames < video_frames_)
        throw JobError(fmt::format("{}: the written video {} ({} of {} frames); disk full?", file.string(),
                                   frames < 0 ? "does not open" : "is incomplete", std::max(frames, 0),
                                   video_frames_));
    }
    return source();
  }
  json manifest_entry() const {
    return video_ ? json{{"video", rel_dir_ + ".mp4"}} : json{{"images", rel_dir_ + "/%06d.png"}};
  }
  capture::ViewSource source() const {
    capture::ViewSource s;
    if (video_)
      s.video = rel_dir_ + ".mp4";
    else
      s.images = rel_dir_ + "/%06d.png";
    return s;
  }

 private:
  fs::path root_;
  std::string rel_dir_;
  bool video_;
  double fps_;
  cv::VideoWriter writer_;
  int video_frames_ = 0;  ///< frames handed to writer_
};

/// The studio's hardware (build_studio): the static ring and each camera's
/// empty-studio background, the head rig, the rig and calibration boards.
struct Studio {
  std::vector<CameraCalibration> statics;
  std::vector<cv::Mat> static_backgrounds;
  HeadRig rig;
  capture::Board rig_board = capture::Board::from_spec(rig_board_spec("aprilgrid"));
  capture::Board calib_board = capture::Board::from_spec(calibration_board_spec("aprilgrid"));
  capture::Board studio_board = capture::Board::from_spec(studio_board_spec("aprilgrid"));
};

json corners_json(const std::vector<CornerView>& corners) {
  json a = json::array();
  for (const CornerView& c : corners) a.push_back(json::array({c.id, c.uv.x(), c.uv.y(), c.visibility}));
  return a;
}

/// Corners of a board seen by a fisheye: 2 when in the valid FOV and the
/// printed side faces the camera (1 instead where `body` is set and hides the
/// corner: T < 0.5 before it), else 0.
std::vector<CornerView> fisheye_corners(const capture::Board& board, const Rigid3& cam_from_board, const CameraModel& cam,
                                        const PosedBody* body, const Rigid3& world_from_cam) {
  std::vector<CornerView> out;
  const bool front = cam_from_board.inverse().translation.z() < 0;
  for (size_t i = 0; i < board.corner_ids().size(); ++i) {
    CornerView c;
    c.id = board.corner_ids()[i];
    const Vec3 p = cam_from_board * board.corner_points()[i];
    const auto uv = project(cam, p);
    if (uv) c.uv = *uv;
    if (uv && in_image(cam, *uv) && front) {
      c.visibility = 2;
      if (body) {
        const Vec3 pw = world_from_cam * p;
        const Vec3 d = pw - world_from_cam.translation;
        if (transmittance(body->gaussians, world_from_cam.translation, d.normalized(), d.norm()) < 0.5)
          c.visibility = 1;
      }
    }
    out.push_back(c);
  }
  return out;
}

std::string subject_id(int i) { return fmt::format("s{:02d}", i + 1); }

capture::BoardSpec aprilgrid_rig_board() {
  capture::BoardSpec s;
  // Few large tags, as a lab would print for a board that the studio ring
  // sees from 2-3 m: 2 × 3 tag36h11 of 140 mm (17.5 mm bits, ~4-5 px per bit
  // in the static 1280×1024 views, where the old 3 × 4 grid of 80 mm tags
  // gave ~2.5 px bits that AprilTag 3 decoded in 2 of 8 views and located
  // 0.3-0.5 px off). 35 mm spacing: two bits, every tag keeps its own
  // one-bit white quiet zone. 0.55 × 0.375 m with the margin: about the
  // checkerboard rig board's 0.48 × 0.41 m.
  s.type = capture::BoardType::aprilgrid;
  s.rows = 2;
  s.cols = 3;
  s.tag_size_m = 0.14;
  s.tag_spacing_m = 0.035;
  s.margin_m = 0.03;
  return s;
}

capture::BoardSpec kalibr_rig_board() {
  // The same 2 × 3 grid of 140 mm tag36h11 as Kalibr's target generator
  // prints it: 2-bit black border (14 mm bits), gaps of 0.3 × the tag size
  // with a black square at every crossing, tag 0 bottom-left.
  capture::BoardSpec s = aprilgrid_rig_board();
  s.tag_spacing_m = 0.3 * s.tag_size_m;
  s.border_bits = 2;
  s.first_tag = capture::FirstTag::bottom_left;
  s.corner_squares = true;
  return s;
}

capture::BoardSpec checkerboard_rig_board() {
  capture::BoardSpec s;
  s.type = capture::BoardType::checkerboard;
  s.inner_cols = 5;  // few large squares: the static cameras see the board small and slanted
  s.inner_rows = 4;
  s.square_size_m = 0.07;
  s.margin_m = 0.03;
  return s;
}

// A board that fills a wide angle of the fisheye's view from 0.3-0.6 m (60-90°
// across): the views that make the OCam intrinsics observable to <= 0.1 px
// (capture's tests/capture/ocam_test_lens.h ViewDesign; a 0.42 m board at
// 0.45-0.85 m left 0.5 px of model error). 0.61 × 0.45 m of tags; 60 mm tags
// are 4-8 px per bit at 1280×1024 from that range.
capture::BoardSpec tag_calibration_board(capture::BoardSpec s) {
  s.rows = 6;
  s.cols = 8;
  s.tag_size_m = 0.06;
  s.tag_spacing_m = 0.018;  // 0.3 × the tag: Kalibr's ratio too
  s.first_id = 100;  // distinct from the rig board's tags
  return s;
}

capture::BoardSpec checkerboard_calibration_board() {
  capture::BoardSpec s = checkerboard_rig_board();
  s.inner_cols = 11;
  s.inner_rows = 8;
  s.square_size_m = 0.05;
  return s;
}

// The studio calibration take's board: large, as a lab prints it for a ring
// that sees it from 2.5-5 m (an A0 sheet): 4 x 6 tags of 120 mm (~4 px per
// bit at 4 m in 1280x1024), or 8 x 5 inner corners of 100 mm squares.
capture::BoardSpec tag_studio_board(capture::BoardSpec s) {
  s.rows = 4;
  s.cols = 6;
  s.tag_size_m = 0.12;
  s.tag_spacing_m = s.corner_squares ? 0.3 * s.tag_size_m : 0.03;
  s.first_id = 200;  // distinct from the rig and calibration boards' tags
  return s;
}

capture::BoardSpec checkerboard_studio_board() {
  capture::BoardSpec s = checkerboard_rig_board();
  s.inner_cols = 8;
  s.inner_rows = 5;
  s.square_size_m = 0.10;
  return s;
}

constexpr SynthBoard kSynthBoards[] = {
    {"aprilgrid", aprilgrid_rig_board, [] { return tag_calibration_board(aprilgrid_rig_board()); },
     [] { return tag_studio_board(aprilgrid_rig_board()); }},
    {"kalibr", kalibr_rig_board, [] { return tag_calibration_board(kalibr_rig_board()); },
     [] { return tag_studio_board(kalibr_rig_board()); }},
    {"checkerboard", checkerboard_rig_board, checkerboard_calibration_board, checkerboard_studio_board},
};

const SynthBoard& synth_board(const std::string& name) {
  for (const SynthBoard& b : kSynthBoards)
    if (b.name == name) return b;
  std::string names;
  for (const SynthBoard& b : kSynthBoards) names += std::string(names.empty() ? "" : ", ") + std::string(b.name);
  throw InputError("board: expected one of " + names + ", got '" + name + "'");
}

}  // namespace

std::span<const SynthBoard> synth_boards() { return kSynthBoards; }

capture::BoardSpec rig_board_spec(const std::string& name) { return synth_board(name).rig(); }

capture::BoardSpec calibration_board_spec(const std::string& name) { return synth_board(name).calibration(); }

capture::BoardSpec studio_board_spec(const std::string& name) { return synth_board(name).studio(); }

Rigid3 studio_calibration_world_from_board(const capture::Board& board, uint64_t seed, int frame) {
  if (frame == 0) return capture::floor_world_from_board(board);
  Random rng = stream(seed, "studio-calibration", static_cast<uint64_t>(frame));
  const double r = 1.2 * std::sqrt(rng.uniform(0.0, 1.0)), phi = rng.uniform(0.0, 2.0 * kPi);
  const Vec3 centre_w(r * std::cos(phi), r * std::sin(phi), rng.uniform(0.6, 1.8));
  // The printed side faces azimuth psi, tilted up by `tilt`; board z (into
  // the board) is the opposite of that facing direction.
  const double psi = frame * deg_to_rad(137.50776) + rng.uniform(-0.2, 0.2);
  const double tilt = deg_to_rad(rng.uniform(-5.0, 35.0)), roll = deg_to_rad(rng.uniform(-30.0, 30.0));
  const Vec3 facing(std::cos(tilt) * std::cos(psi), std::cos(tilt) * std::sin(psi), std::sin(tilt));
  const Vec3 z = -facing;
  const Vec3 x0 = Vec3(-std::sin(psi), std::cos(psi), 0.0);  // horizontal, across the facing direction
  const Vec3 x = Eigen::AngleAxisd(roll, z) * x0;
  Mat3 R;
  R.col(0) = x;
  R.col(1) = z.cross(x);
  R.col(2) = z;
  return Rigid3(R, centre_w - R * board.centre_m());
}

BodyModel subject_body(uint64_t seed, int subject_index) {
  Random rng = stream(seed, "subject", static_cast<uint64_t>(subject_index));
  tracker::BodyShape shape;
  shape.height_m = rng.uniform(1.62, 1.88);
  for (int j = 0; j < kNumJoints; ++j) shape.bone_scale[j] = 1.0 + rng.uniform(-0.03, 0.03);
  const double build = rng.uniform(0.9, 1.15);
  for (int j = 0; j < kNumJoints; ++j) shape.girth_scale[j] = build * (1.0 + rng.uniform(-0.04, 0.04));
  // Keep the body symmetric: the left side copies the right.
  for (int j = 0; j < kNumJoints; ++j) {
    const int m = kJointFlip[j];
    if (m > j) {
      shape.bone_scale[m] = shape.bone_scale[j];
      shape.girth_scale[m] = shape.girth_scale[j];
    }
  }
  tracker::Appearance look;
  const std::array<Vec3, 6> shirts = {Vec3(0.20, 0.35, 0.75), Vec3(0.75, 0.20, 0.20), Vec3(0.85, 0.75, 0.20),
                                      Vec3(0.55, 0.25, 0.60), Vec3(0.90, 0.90, 0.88), Vec3(0.20, 0.55, 0.60)};
  const std::array<Vec3, 4> skins = {Vec3(0.85, 0.62, 0.50), Vec3(0.70, 0.50, 0.38), Vec3(0.50, 0.34, 0.24),
                                     Vec3(0.93, 0.76, 0.65)};
  look.colour_rgb[static_cast<int>(tracker::Garment::kShirt)] = shirts[rng.next_u64() % shirts.size()];
  look.colour_rgb[static_cast<int>(tracker::Garment::kSkin)] = skins[rng.next_u64() % skins.size()];
  const double tr = rng.uniform(0.12, 0.40);
  look.colour_rgb[static_cast<int>(tracker::Garment::kTrousers)] = Vec3(tr, tr * 0.95, tr * 1.1);
  return BodyModel(shape, look);
}

SurfaceBody surface_subject_body(uint64_t seed, int subject_index, const BodyModel& skeleton) {
  Random rng = stream(seed, "surface-subject", static_cast<uint64_t>(subject_index));
  const SurfaceShape shape = random_surface_shape(rng, skeleton.shape());
  const SurfaceLook look = random_surface_look(rng, skeleton.appearance());
  return SurfaceBody(skeleton, shape, look);
}

void SynthOptions::validate(const std::string& where) const {
  const SynthOptions& o = *this;
  if (o.out_dir.empty()) throw_input_error(where, "out_dir: an output folder is required");
  if (o.frames < 1 || o.frames > 100000) throw_input_error(where, "frames: expected 1..100000, got {}", o.frames);
  if (o.calibration_frames < 0)
    throw_input_error(where, "calibration_frames: must be >= 0, got {}", o.calibration_frames);
  if (o.cameras < 2 || o.cameras > 64) throw_input_error(where, "cameras: expected 2..64, got {}", o.cameras);
  if (o.width < 64 || o.height < 64 || o.width > 8192 || o.height > 8192)
    throw_input_error(where, "width x height: expected 64..8192 per side, got {}x{}", o.width, o.height);
  if (!(o.noise_sigma >= 0 && o.noise_sigma <= 50))
    throw_input_error(where, "noise_sigma: expected 0..50 grey levels, got {}", o.noise_sigma);
  if (o.subjects < 1 || o.subjects > 16) throw_input_error(where, "subjects: expected 1..16, got {}", o.subjects);
  if (o.body != "gaussians" && o.body != "surface")
    throw_input_error(where, "body: expected gaussians or surface, got '{}'", o.body);
  if (!(o.mocap.noise_sigma_m >= 0 && o.mocap.noise_sigma_m <= 0.2))
    throw_input_error(where, "mocap.noise_sigma_m: expected 0..0.2 m, got {}", o.mocap.noise_sigma_m);
  if (!(std::abs(o.mocap.world_yaw_deg) <= 360.0))
    throw_input_error(where, "mocap.world_yaw_deg: expected -360..360 degrees, got {}", o.mocap.world_yaw_deg);
  if (!(o.mocap.world_shift_m.allFinite() && o.mocap.world_shift_m.cwiseAbs().maxCoeff() <= 100.0))
    throw_input_error(where, "mocap.world_shift_m: expected finite metres within 100 m of the studio, got ({}, {}, {})",
                      o.mocap.world_shift_m.x(), o.mocap.world_shift_m.y(), o.mocap.world_shift_m.z());
  for (const std::string& kind : o.sequences)
    if (std::find(std::begin(kSequenceKinds), std::end(kSequenceKinds), kind) == std::end(kSequenceKinds))
      throw_input_error(where, "sequences: unknown sequence kind '{}' (expected capture, fisheye_calibration, hand_eye or "
                        "studio_calibration)",
                        kind);
  if (o.studio_calibration_frames < 0 || o.studio_calibration_frames > 100000)
    throw_input_error(where, "studio_calibration_frames: expected 0..100000, got {}", o.studio_calibration_frames);
  if (o.sequences.count("studio_calibration") && o.studio_calibration_frames == 0)
    throw_input_error(where, "sequences: studio_calibration asked for, but studio_calibration_frames is 0");
  if (o.calibration_frames == 0 && !o.sequences.empty() && !o.sequences.count("capture") &&
      (o.sequences.count("fisheye_calibration") || o.sequences.count("hand_eye")))
    throw_input_error(where, "sequences: only calibration sequences asked for, but calibration_frames is 0");
  rig_board_spec(o.board);
  if (!o.custom_motion) make_builtin_motion(o.motion, BodyModel());
}

namespace {

/// Where a session is written: `tmp`, a staging folder beside `target`,
/// renamed over it only once every file is in place (publish()).
struct Staging {
  fs::path target, tmp;
};

// Checks the target (a folder, empty unless --force) and makes a fresh staging
// folder beside it (same file system, so publish() is a rename): a failed run
// leaves the target as it was, and no reader ever sees half a session.
Staging make_staging_folder(const SynthOptions& o) {
  Staging s;
  s.target = fs::absolute(o.out_dir).lexically_normal();
  if (fs::exists(s.target)) {
    if (!fs::is_directory(s.target)) throw InputError(s.target.string() + ": exists and is not a folder");
    if (!fs::is_empty(s.target) && !o.force)
      throw InputError(s.target.string() + ": folder is not empty (use --force to replace it)");
  }
  const fs::path parent = s.target.has_parent_path() ? s.target.parent_path() : fs::current_path();
  fs::create_directories(parent);
  s.tmp = parent / fmt::format(".{}.synth-tmp-{}", s.target.filename().string(), ::getpid());
  fs::remove_all(s.tmp);
  fs::create_directories(s.tmp);
  return s;
}

// Replaces the target with the staging folder, now that everything is written.
void publish(const Staging& s) {
  if (fs::exists(s.target)) fs::remove_all(s.target);
  fs::rename(s.tmp, s.target);
}

// The studio's hardware, drawn from the seed: the static ring, the two boards
// that --board names, the head rig (which mounts the rig board, so it is made
// once the board's size is known) and each static camera's empty-studio
// background, rendered once for every frame of every sequence.
Studio build_studio(const SynthOptions& o) {
  Studio st;
  StaticCameraOptions sco;
  sco.count = o.cameras;
  sco.width = o.width;
  sco.height = o.height;
  st.statics = make_static_cameras(sco, o.seed);
  st.rig_board = capture::Board::from_spec(rig_board_spec(o.board), "rig board");
  st.calib_board = capture::Board::from_spec(calibration_board_spec(o.board), "calibration board");
  st.studio_board = capture::Board::from_spec(studio_board_spec(o.board), "studio calibration board");
  HeadRigOptions hro;
  hro.width = o.width;
  hro.height = o.height;
  hro.board_min_m = st.rig_board.min_xy_m();
  hro.board_max_m = st.rig_board.max_xy_m();
  st.rig = make_head_rig(hro, o.seed);
  for (const auto& c : st.statics) st.static_backgrounds.push_back(static_background(c.model, *c.cam_from_world));
  return st;
}

// What a lab hands over beside its recordings: the two board files, every
// camera's calibration file (OpenCV YAML for the static cameras, OCamCalib's
// calib_results text for the fisheyes) and the manifest that names them. The
// sequences join the manifest as they are written.
capture::Session write_studio_calibration(const Studio& st, const SynthOptions& o, const fs::path& tmp) {
  fs::create_directories(tmp / "boards");
  st.rig_board.save(tmp / "boards/rig_board.json");
  st.calib_board.save(tmp / "boards/calib_board.json");
  capture::Session session;
  session.name = fmt::format("synth-seed{}", o.seed);
  session.created_by = "egocap synth 0.1.0";
  session.board = "boards/rig_board.json";
  for (const auto& c : st.statics) {
    const std::string rel = "calibration/static/" + c.name + ".yml";
    fs::create_directories(tmp / "calibration/static");
    save_camera_file(c, tmp / rel);
    session.static_cameras.push_back({c.name, rel});
  }
  for (const auto& f : st.rig.fisheyes) {
    const std::string rel = "calibration/fisheye/" + f.name + ".txt";
    fs::create_directories(tmp / "calibration/fisheye");
    save_ocam_txt(std::get<OCamCamera>(f.model), tmp / rel);
    session.fisheye_cameras.push_back({f.name, rel, std::nullopt});
  }
  return session;
}

// The rig's true geometry (truth/rig.json and truth/board_from_<camera>.json),
// and the same rig.json as the session's rig calibration, as a lab's session
// carries it once the rig is calibrated (board and fisheye poses in the rig
// frame): capture's poses are then world_from_rig and annotate has each
// camera's rig_from_camera without a hand-eye solve first. `egocap calibrate
// rig --update-session` replaces it with the rig it solves from the hand_eye
// sequence.
void write_rig(const Studio& st, const fs::path& tmp, capture::Session& session) {
  fs::create_directories(tmp / "truth");
  json rig = {{"format", "egocap-rig"}, {"version", 1}, {"rig_from_board", rigid_to_json(st.rig.rig_from_board)}};
  json cams = json::array();
  for (size_t c = 0; c < st.rig.fisheyes.size(); ++c) {
    cams.push_back({{"name", st.rig.fisheyes[c].name}, {"rig_from_camera", rigid_to_json(st.rig.rig_from_fisheye[c])}});
    write_json_file(tmp / "truth" / ("board_from_" + st.rig.fisheyes[c].name + ".json"),
                    rigid_to_json(st.rig.rig_from_board.inverse() * st.rig.rig_from_fisheye[c]));
  }
  rig["cameras"] = cams;
  write_json_file(tmp / "truth/rig.json", rig);
  fs::create_directories(tmp / "calibration/rig");
  write_json_file(tmp / "calibration/rig/rig.json", rig);
  session.rig = "calibration/rig/rig.json";
}

// The subjects' bodies, each from its own stream of the seed, and their
// manifest entries: from two subjects on, the last quarter (at least one) is
// the validation split, as the paper holds out whole subjects.
std::vector<BodyModel> make_subjects(const SynthOptions& o, capture::Session& session) {
  std::vector<BodyModel> bodies;
  for (int s = 0; s < o.subjects; ++s) {
    bodies.push_back(subject_body(o.seed, s));
    const bool validation = o.subjects >= 2 && s >= o.subjects - std::max(1, o.subjects / 4);
    session.subjects.push_back({subject_id(s), validation ? "validation" : "train"});
  }
  return bodies;
}

// truth/studio.json without its sequences (each adds its entry): the frames'
// conventions, every camera's true calibration and pose, the subjects.
json studio_truth_json(const SynthOptions& o, const Studio& st, const std::vector<BodyModel>& bodies) {
  json studio_truth = {{"format", "egocap-truth-studio"},
                       {"version", 1},
                       {"seed", o.seed},
                       {"world_frame", "studio: z up, metres, origin on the floor at the volume centre"},
                       {"rig_frame", "origin between the fisheye centres, axes as the head (x forward, y left, z up)"},
                       {"head_from_rig", rigid_to_json(st.rig.head_from_rig)},
                       {"image_noise_sigma", o.noise_sigma},
                       {"body", o.body},
                       {"static_cameras", json::array()},
                       {"fisheye_cameras", json::array()},
                       {"subjects", json::array()},
                       {"sequences", json::array()}};
  for (const auto& c : st.statics)
    studio_truth["static_cameras"].push_back({{"name", c.name}, {"calibration", camera_model_to_json(c.model)},
                                              {"cam_from_world", rigid_to_json(*c.cam_from_world)}});
  for (size_t c = 0; c < st.rig.fisheyes.size(); ++c) {
    const auto& oc = std::get<OCamCamera>(st.rig.fisheyes[c].model);
    studio_truth["fisheye_cameras"].push_back({{"name", st.rig.fisheyes[c].name},
                                               {"calibration", camera_model_to_json(oc)},
                                               {"valid_fov_deg", 2.0 * rad_to_deg(oc.max_angle_rad)},
                                               {"rig_from_camera", rigid_to_json(st.rig.rig_from_fisheye[c])}});
  }
  for (int s = 0; s < o.subjects; ++s)
    studio_truth["subjects"].push_back({{"id", subject_id(s)}, {"height_m", bodies[s].shape().height_m}});
  return studio_truth;
}

/// The session being written, which every sequence adds to: its files go
/// under `tmp`, its entry to `session` and `studio_truth`.
struct SessionOut {
  fs::path tmp;               ///< the staging folder
  capture::Session session;   ///< session.json
  json studio_truth;          ///< truth/studio.json
  json mocap_truth;           ///< truth/mocap.json (capture sequences)
  Progress& progress;         ///< one frame per advance
  SynthSummary& summary;      ///< images_written grows per image
};

// A sequence's manifest entry, before its views and mocap are known.
capture::SessionSequence sequence_entry(const std::string& name, const std::string& subject,
                                        storage::SequenceKind kind, int num_frames, double frame_rate_hz) {
  capture::SessionSequence ss;
  ss.name = name;
  ss.subject = subject;
  ss.kind = kind;
  ss.num_frames = num_frames;
  ss.frame_rate_hz = frame_rate_hz;
  return ss;
}

// One sink per camera, at <dir>/<camera name> in the staging folder.
std::vector<ViewSink> view_sinks(const fs::path& tmp, const std::string& dir,
                                 const std::vector<CameraCalibration>& cameras, const SynthOptions& o) {
  std::vector<ViewSink> sinks;
  for (const auto& c : cameras) sinks.emplace_back(tmp, dir + "/" + c.name, o.video, o.frame_rate_hz);
  return sinks;
}

// Closes each camera's sink and records where its frames are (ViewSink::finish
// checks a written video).
void finish_views(std::vector<ViewSink>& sinks, const std::vector<CameraCalibration>& cameras,
                  std::map<std::string, capture::ViewSource>& views) {
  for (size_t c = 0; c < cameras.size(); ++c) views[cameras[c].name] = sinks[c].finish();
}

// The header of a sequence's truth/<seq>/rig_poses.json; calibration
// sequences also record where their calibration board stands.
json rig_poses_json(const std::string& seq, double frame_rate_hz, const Rigid3* world_from_calibration_board) {
  json j = {{"format", "egocap-truth-rig-poses"}, {"version", 1}, {"sequence", seq},
            {"frame_rate_hz", frame_rate_hz}, {"frames", json::array()}};
  if (world_from_calibration_board)
    j["world_from_calibration_board"] = rigid_to_json(*world_from_calibration_board);
  return j;
}

// One frame of rig_poses.json (world_from_head where a body wears the rig).
json rig_frame_json(int i, double t, const Rigid3& world_from_rig, const Rigid3* world_from_head) {
  json f = {{"frame", i}, {"time_s", t}, {"world_from_rig", rigid_to_json(world_from_rig)}};
  if (world_from_head) f["world_from_head"] = rigid_to_json(*world_from_head);
  return f;
}

// The header of a sequence's truth/<seq>/board_corners.json: the board whose
// corners the views see, and the second board where the fisheyes see another.
json board_corners_json(const std::string& seq, const char* board, const char* calibration_board) {
  json j = {{"format", "egocap-truth-board-corners"}, {"version", 1}, {"sequence", seq},
            {"board", board}, {"frames", json::array()}};
  if (calibration_board) j["calibration_board"] = calibration_board;
  return j;
}

// Every static camera's view of the rig board (and the body) at frame i: the
// images go to `sinks`; returns each view's corner truth by camera name.
// Noise from stream_seed(seed, noise_purpose, noise_index, camera).
json write_static_board_views(const Studio& st, const PosedBody& posed, const Rigid3& world_from_board,
                              const ViewOptions& vo, uint64_t seed, std::string_view noise_purpose,
                              uint64_t noise_index, int i, std::vector<ViewSink>& sinks, SynthSummary& summary) {
  json views = json::object();
  for (size_t c = 0; c < st.statics.size(); ++c) {
    const StaticFrame sf = render_static_view(posed, st.rig_board, world_from_board, st.statics[c].model,
                                              *st.statics[c].cam_from_world, st.static_backgrounds[c], vo,
                                              stream_seed(seed, noise_purpose, noise_index, c));
    sinks[c].write(i, sf.image_bgr8);
    views[st.statics[c].name] = corners_json(sf.corners);
    ++summary.images_written;
  }
  return views;
}

// Every fisheye's view of the calibration board at frame i (with the body in
// front of it when `body` is set): the images go to `sinks`; returns each
// view's corner truth by camera name. Noise from stream_seed(seed,
// noise_purpose, i, camera).
json write_fisheye_board_views(const Studio& st, const Rigid3& world_from_calib, const Rigid3& world_from_rig,
                               const PosedBody* body, const ViewOptions& vo, uint64_t seed,
                               std::string_view noise_purpose, int i, std::vector<ViewSink>& sinks,
                               SynthSummary& summary) {
  json views = json::object();
  for (int c = 0; c < static_cast<int>(st.rig.fisheyes.size()); ++c) {
    const Rigid3 wfc = world_from_rig * st.rig.rig_from_fisheye[c];
    const cv::Mat img = render_fisheye_board_view(st.calib_board, world_from_calib, st.rig.fisheyes[c].model,
                                                  wfc.inverse(), body, vo,
                                                  stream_seed(seed, noise_purpose, static_cast<uint64_t>(i), c));
    sinks[c].write(i, img);
    ++summary.images_written;
    views[st.rig.fisheyes[c].name] = corners_json(
        fisheye_corners(st.calib_board, wfc.inverse() * world_from_calib, st.rig.fisheyes[c].model, body, wfc));
  }
  return views;
}

/// The truth documents of a capture sequence, filled frame by frame.
struct CaptureTruth {
  json rig_poses, body_poses, labels3d, corners;
  std::vector<json> labels2d;  ///< per fisheye, rig order
};

// The capture truth's headers: what each document holds and how its
// visibility classes are defined (the surface body's occlusion test differs
// from the Gaussians').
CaptureTruth capture_truth_documents(const std::string& seq, const std::string& subject, const BodyModel& body,
                                     const Studio& st, const SynthOptions& o, bool surface_views) {
  CaptureTruth t;
  t.rig_poses = rig_poses_json(seq, o.frame_rate_hz, nullptr);
  t.body_poses = {{"format", "egocap-truth-body-poses"}, {"version", 1}, {"sequence", seq},
                  {"subject", subject}, {"height_m", body.shape().height_m},
                  {"parameters", json::array()}, {"frames", json::array()}};
  for (const auto& d : tracker::pose_dofs()) t.body_poses["parameters"].push_back(std::string(d.name));
  t.labels3d = {{"format", "egocap-truth-labels3d"}, {"version", 1}, {"sequence", seq},
                {"frame", "world"}, {"labels", json::array()}, {"frames", json::array()}};
  for (const auto& n : kLabelNames) t.labels3d["labels"].push_back(std::string(n));
  for (const auto& f : st.rig.fisheyes)
    t.labels2d.push_back(
        {{"format", "egocap-truth-labels2d"}, {"version", 1}, {"sequence", seq},
         {"camera", f.name}, {"width", o.width}, {"height", o.height},
         {"labels", t.labels3d["labels"]},
         {"visibility", surface_views
                            ? "COCO: 0 outside the valid field of view or the image, 1 occluded by the "
                              "surface body (the segment camera -> label crosses a primitive not of the "
                              "label's own segments), 2 visible"
                            : "COCO: 0 outside the valid field of view or the image, 1 occluded by the body, 2 visible"},
         {"frames", json::array()}});
  t.corners = board_corners_json(seq, "boards/rig_board.json", nullptr);
  return t;
}

// The frame's truth in the world: the rig's pose, the body's pose parameters
// and the labels' 3D points.
void record_body_truth(int i, double t, const MotionSample& ms, const PosedBody& posed,
                       const Rigid3& world_from_rig, CaptureTruth& truth) {
  truth.rig_poses["frames"].push_back(rig_frame_json(i, t, world_from_rig, &ms.world_from_head));
  json theta = json::array();
  for (double v : ms.pose.theta_rad) theta.push_back(v);
  truth.body_poses["frames"].push_back(
      {{"frame", i}, {"world_from_head", rigid_to_json(ms.world_from_head)}, {"theta_rad", theta}});
  json pts = json::array();
  for (const Vec3& p : posed.labels_in_world) pts.push_back(vec_json(p));
  truth.labels3d["frames"].push_back({{"frame", i}, {"points_m", pts}});
}

/// The surface body of a frame as posed, and with every primitive 1 cm larger
/// and smaller: the class a label would have then says which labels sit within
/// 1 cm of a silhouette edge.
struct SurfacePoses {
  static constexpr double kMarginM = 0.01;
  PosedSurfaceBody exact, grown, shrunk;
};

SurfacePoses pose_surface(const SurfaceBody& surface, const PosedBody& posed) {
  SurfacePoses p;
  p.exact = surface.pose(posed.world_from_joint);
  p.grown = surface.pose(posed.world_from_joint, SurfacePoses::kMarginM);
  p.shrunk = surface.pose(posed.world_from_joint, -SurfacePoses::kMarginM);
  return p;
}

// One fisheye frame's 2D labels: each label's pixel and COCO class (0 outside
// the valid field of view or the image; else 2 or 1 as the body hides it or
// not — the Gaussians' transmittance, ignoring the label's own segments, or
// the surface body's primitives), and with the surface body the classes with
// the occluders grown and shrunk by 1 cm.
json fisheye_frame_labels(int i, const PosedBody& posed, const SurfacePoses* surfaces, const FisheyeFrame& ff,
                          const CameraModel& model, const Rigid3& world_from_cam, const Rigid3& cam_from_world,
                          const std::vector<std::vector<bool>>& own, const SynthOptions& o) {
  json kps = json::array(), grown = json::array(), shrunk = json::array();
  for (int l = 0; l < kNumLabels; ++l) {
    const Vec3& pw = posed.labels_in_world[l];
    const auto uv = project(model, cam_from_world * pw);
    int vis = 0, vis_grown = 0, vis_shrunk = 0;
    if (uv && in_image(model, *uv)) {
      const int u = std::clamp(static_cast<int>(std::lround(uv->x())), 0, o.width - 1);
      const int v = std::clamp(static_cast<int>(std::lround(uv->y())), 0, o.height - 1);
      if (ff.valid.at<uint8_t>(v, u) != 0) {
        const Vec3& eye = world_from_cam.translation;
        if (surfaces) {
          const auto label = static_cast<Label>(l);
          vis = surface_label_visibility(surfaces->exact, eye, pw, label);
          vis_grown = surface_label_visibility(surfaces->grown, eye, pw, label);
          vis_shrunk = surface_label_visibility(surfaces->shrunk, eye, pw, label);
        } else {
          const Vec3 d = pw - eye;
          vis = transmittance(posed.gaussians, eye, d.normalized(), d.norm(), own[l]) >= 0.5 ? 2 : 1;
        }
      }
    }
    if (vis == 0)
      kps.push_back(json::array({0.0, 0.0, 0}));
    else
      kps.push_back(json::array({uv->x(), uv->y(), vis}));
    grown.push_back(vis_grown);
    shrunk.push_back(vis_shrunk);
  }
  json frame_labels = {{"frame", i}, {"keypoints", kps}};
  if (surfaces) {
    frame_labels["visibility_occluders_grown_1cm"] = grown;
    frame_labels["visibility_occluders_shrunk_1cm"] = shrunk;
  }
  return frame_labels;
}

// The mocap system's export of the whole clip (BVH, its own noise stream) and
// its truth (the clock offset and registration annotate must recover).
void write_mocap(const SynthOptions& o, int s, const BodyModel& body, const Motion& motion, const std::string& seq,
                 const std::string& sdir, capture::SessionSequence& ss, SessionOut& out) {
  const MocapExport mx = export_mocap_bvh(body, motion, (o.frames - 1) / o.frame_rate_hz, o.mocap,
                                          stream_seed(o.seed, "mocap", static_cast<uint64_t>(s)));
  fs::create_directories(out.tmp / sdir);
  write_text_file_atomic(out.tmp / sdir / "mocap.bvh", mx.bvh_text);
  json mt = mx.truth;
  mt["file"] = sdir + "/mocap.bvh";
  out.mocap_truth["sequences"][seq] = mt;
  ss.mocap = capture::SessionMocap{sdir + "/mocap.bvh", "bvh"};
}

// Subject s performs the motion: per frame the static views (rig board and
// body), the fisheye views of the body on green screen with their alpha and
// garment masks and 2D labels, the world truth; then the mocap export.
void write_capture_sequence(const SynthOptions& o, const Studio& st, int s, const BodyModel& body,
                            const std::string& motion_name, SessionOut& out) {
  const Motion motion = o.custom_motion ? *o.custom_motion : make_builtin_motion(o.motion, body);
  const std::string seq = o.subjects > 1 ? fmt::format("{}_{}", motion_name, subject_id(s)) : motion_name;
  const std::string sdir = "sequences/" + seq;
  const fs::path tdir = out.tmp / "truth" / seq;
  fs::create_directories(tdir);
  capture::SessionSequence ss =
      sequence_entry(seq, subject_id(s), storage::SequenceKind::kCapture, o.frames, o.frame_rate_hz);
  std::vector<ViewSink> static_sinks = view_sinks(out.tmp, sdir + "/static", st.statics, o);
  std::vector<ViewSink> fish_sinks = view_sinks(out.tmp, sdir + "/fisheye", st.rig.fisheyes, o);
  std::vector<std::vector<bool>> own(kNumLabels);
  for (int l = 0; l < kNumLabels; ++l) own[l] = label_own_segments(body, static_cast<Label>(l));
  const bool surface_views = o.body == "surface";
  const std::optional<SurfaceBody> surface =
      surface_views ? std::optional<SurfaceBody>(surface_subject_body(o.seed, s, body)) : std::nullopt;
  CaptureTruth truth = capture_truth_documents(seq, subject_id(s), body, st, o, surface_views);
  for (const auto& f : st.rig.fisheyes) {
    fs::create_directories(tdir / ("alpha_" + f.name));
    fs::create_directories(tdir / ("garment_" + f.name));
  }
  ViewOptions vo;
  vo.noise_sigma = o.noise_sigma;
  vo.body_supersampling = o.body_supersampling;
  vo.num_threads = o.num_threads;
  for (int i = 0; i < o.frames; ++i) {
    const double t = i / o.frame_rate_hz;
    const MotionSample ms = motion(t);
    const PosedBody posed = body.forward(ms.world_from_head, ms.pose);
    const std::optional<SurfacePoses> surfaces =
        surface ? std::optional<SurfacePoses>(pose_surface(*surface, posed)) : std::nullopt;
    const Rigid3 world_from_rig = ms.world_from_head * st.rig.head_from_rig;
    const Rigid3 world_from_board = world_from_rig * st.rig.rig_from_board;
    record_body_truth(i, t, ms, posed, world_from_rig, truth);
    const json views = write_static_board_views(st, posed, world_from_board, vo, o.seed, "static-noise",
                                                static_cast<uint64_t>(s * 100000 + i), i, static_sinks, out.summary);
    truth.corners["frames"].push_back({{"frame", i}, {"static_views", views}});
    for (int c = 0; c < static_cast<int>(st.rig.fisheyes.size()); ++c) {
      const Rigid3 world_from_cam = world_from_rig * st.rig.rig_from_fisheye[c];
      const Rigid3 cam_from_world = world_from_cam.inverse();
      const CameraModel& model = st.rig.fisheyes[c].model;
      const uint64_t noise_seed = stream_seed(o.seed, "fisheye-noise", static_cast<uint64_t>(s * 100000 + i), c);
      const FisheyeFrame ff = surfaces ? render_surface_fisheye_view(surfaces->exact, model, cam_from_world, vo, noise_seed)
                                       : render_fisheye_view(posed, model, cam_from_world, vo, noise_seed);
      fish_sinks[c].write(i, ff.image_bgr8);
      cv::Mat alpha8;
      ff.alpha.convertTo(alpha8, CV_8U, 255.0);
      const std::string name = st.rig.fisheyes[c].name;
      write_image(tdir / ("alpha_" + name) / fmt::format("{:06d}.png", i), alpha8);
      write_image(tdir / ("garment_" + name) / fmt::format("{:06d}.png", i), ff.garment_id);
      out.summary.images_written += 3;
      truth.labels2d[c]["frames"].push_back(fisheye_frame_labels(
          i, posed, surfaces ? &*surfaces : nullptr, ff, model, world_from_cam, cam_from_world, own, o));
    }
    out.progress.advance();
  }
  finish_views(static_sinks, st.statics, ss.static_views);
  finish_views(fish_sinks, st.rig.fisheyes, ss.fisheye_views);
  write_mocap(o, s, body, motion, seq, sdir, ss, out);
  write_json_file(tdir / "rig_poses.json", truth.rig_poses);
  write_json_file(tdir / "body_poses.json", truth.body_poses);
  write_json_file(tdir / "labels3d.json", truth.labels3d);
  for (size_t c = 0; c < st.rig.fisheyes.size(); ++c)
    write_json_file(tdir / ("labels2d_" + st.rig.fisheyes[c].name + ".json"), truth.labels2d[c]);
  write_json_file(tdir / "board_corners.json", truth.corners);
  out.session.sequences.push_back(ss);
  out.studio_truth["sequences"].push_back({{"name", seq}, {"kind", "capture"}, {"subject", subject_id(s)},
                                           {"motion", motion_name}});
}

// Where the fisheye calibration's board stands: upright, its centre at
// `centre_w`, its rows along world −y, its columns down, its normal along +x.
Rigid3 fisheye_calibration_world_from_board(const capture::Board& board, const Vec3& centre_w) {
  const Vec3 centre_b = board.centre_m();
  Mat3 rb;
  rb.col(0) = Vec3(0, -1, 0);
  rb.col(1) = Vec3(0, 0, -1);
  rb.col(2) = Vec3(1, 0, 0);
  return Rigid3(rb, centre_w - rb * centre_b);
}

// Camera `cam`'s pose for its k-th view of the board centred at
// `board_centre_w` (the design of write_fisheye_calibration_sequence). Draws
// from `rng`, in this order: the ring offset, the azimuth jitter, the
// distance, the tilt, its azimuth, the roll.
Rigid3 fisheye_calibration_world_from_cam(Random& rng, int cam, int k, const Vec3& board_centre_w) {
  // Direction of the board centre in the camera: off-axis angle in ring
  // k % 10 of 10 (equal solid angle), azimuth by the golden angle.
  const double alpha = deg_to_rad(88.0) * std::sqrt((k % 10 + rng.uniform(0.0, 1.0)) / 10.0);
  const double phi = 2.39996323 * k + kPi * cam + rng.uniform(-0.3, 0.3);
  const Vec3 u(std::sin(alpha) * std::cos(phi), std::sin(alpha) * std::sin(phi), std::cos(alpha));
  const double dist = rng.uniform(0.3, 0.6);
  // Viewing direction towards the board, tilted 10-55° off its normal.
  const double tilt = deg_to_rad(rng.uniform(10.0, 55.0)), tilt_az = rng.uniform(0.0, 2 * kPi);
  const Vec3 w = (Vec3(1, 0, 0) + std::tan(tilt) * Vec3(0, std::cos(tilt_az), std::sin(tilt_az))).normalized();
  const Mat3 world_from_cam_rotation = Eigen::Quaterniond::FromTwoVectors(u, w).toRotationMatrix() *
                                       Eigen::AngleAxisd(rng.uniform(-kPi, kPi), u).toRotationMatrix();
  return Rigid3(world_from_cam_rotation, board_centre_w - dist * w);
}

// Fisheye intrinsics: a static vertical board, the rig moved in front of it
// so that the board appears all over each lens's field of view. Frame i
// places the board for camera i % n_fish (its view k = i / n_fish); the
// other lens sees the board where it happens to fall (or not at all).
// The design is the one that reaches <= 0.1 px of model error in capture's
// corner-level test (tests/capture/ocam_test_lens.h make_views): the board
// centre at 0.3-0.6 m, its direction cycling through 10 rings of off-axis
// angle up to 88° (so that even a short sequence reaches the rim), the
// board normal 10-55° off the viewing ray, any roll.
void write_fisheye_calibration_sequence(const SynthOptions& o, const Studio& st, SessionOut& out) {
  const std::string seq = "fisheye_calibration";
  const fs::path tdir = out.tmp / "truth" / seq;
  fs::create_directories(tdir);
  const int n_fish = static_cast<int>(st.rig.fisheyes.size());
  const Vec3 board_centre_w(1.5, 0.0, 1.2);
  const Rigid3 world_from_calib = fisheye_calibration_world_from_board(st.calib_board, board_centre_w);
  capture::SessionSequence ss = sequence_entry(seq, subject_id(0), storage::SequenceKind::kFisheyeCalibration,
                                               o.calibration_frames, o.frame_rate_hz);
  ss.calibration_board = "boards/calib_board.json";
  std::vector<ViewSink> sinks = view_sinks(out.tmp, "sequences/" + seq + "/fisheye", st.rig.fisheyes, o);
  json rig_poses = rig_poses_json(seq, o.frame_rate_hz, &world_from_calib);
  json corners = board_corners_json(seq, "boards/calib_board.json", nullptr);
  ViewOptions vo;
  vo.noise_sigma = o.noise_sigma;
  vo.num_threads = o.num_threads;
  Random rng = stream(o.seed, "fisheye-calibration");
  for (int i = 0; i < o.calibration_frames; ++i) {
    const int cam = i % n_fish, k = i / n_fish;
    const Rigid3 world_from_cam = fisheye_calibration_world_from_cam(rng, cam, k, board_centre_w);
    const Rigid3 world_from_rig = world_from_cam * st.rig.rig_from_fisheye[cam].inverse();
    rig_poses["frames"].push_back(rig_frame_json(i, i / o.frame_rate_hz, world_from_rig, nullptr));
    const json fviews = write_fisheye_board_views(st, world_from_calib, world_from_rig, nullptr, vo, o.seed,
                                                  "fcal-noise", i, sinks, out.summary);
    corners["frames"].push_back({{"frame", i}, {"fisheye_views", fviews}});
    out.progress.advance();
  }
  finish_views(sinks, st.rig.fisheyes, ss.fisheye_views);
  write_json_file(tdir / "rig_poses.json", rig_poses);
  write_json_file(tdir / "board_corners.json", corners);
  out.session.sequences.push_back(ss);
  out.studio_truth["sequences"].push_back({{"name", seq}, {"kind", "fisheye_calibration"}, {"subject", subject_id(0)}});
}

// Hand–eye: a board on the floor in front of the wearer; the static cameras
// see the rig's board while the head looks around, the fisheyes see the
// floor board (with the body in front of it).
void write_hand_eye_sequence(const SynthOptions& o, const Studio& st, const BodyModel& body, SessionOut& out) {
  const std::string seq = "hand_eye";
  const fs::path tdir = out.tmp / "truth" / seq;
  fs::create_directories(tdir);
  const Rigid3 world_from_calib = hand_eye_world_from_calibration_board(st.calib_board);
  capture::SessionSequence ss = sequence_entry(seq, subject_id(0), storage::SequenceKind::kHandEye,
                                               o.calibration_frames, o.frame_rate_hz);
  ss.calibration_board = "boards/calib_board.json";
  std::vector<ViewSink> static_sinks = view_sinks(out.tmp, "sequences/" + seq + "/static", st.statics, o);
  std::vector<ViewSink> fish_sinks = view_sinks(out.tmp, "sequences/" + seq + "/fisheye", st.rig.fisheyes, o);
  json rig_poses = rig_poses_json(seq, o.frame_rate_hz, &world_from_calib);
  json corners = board_corners_json(seq, "boards/rig_board.json", "boards/calib_board.json");
  ViewOptions vo;
  vo.noise_sigma = o.noise_sigma;
  vo.num_threads = o.num_threads;
  for (int i = 0; i < o.calibration_frames; ++i) {
    const double t = i / o.frame_rate_hz * 4.0;  // a faster look-around: poses differ between frames
    const MotionSample ms = hand_eye_motion(body, t);
    const PosedBody posed = body.forward(ms.world_from_head, ms.pose);
    const Rigid3 world_from_rig = ms.world_from_head * st.rig.head_from_rig;
    const Rigid3 world_from_board = world_from_rig * st.rig.rig_from_board;
    rig_poses["frames"].push_back(rig_frame_json(i, i / o.frame_rate_hz, world_from_rig, &ms.world_from_head));
    const json sviews = write_static_board_views(st, posed, world_from_board, vo, o.seed, "he-static-noise",
                                                 static_cast<uint64_t>(i), i, static_sinks, out.summary);
    const json fviews = write_fisheye_board_views(st, world_from_calib, world_from_rig, &posed, vo, o.seed,
                                                  "he-fish-noise", i, fish_sinks, out.summary);
    corners["frames"].push_back({{"frame", i}, {"static_views", sviews}, {"fisheye_views", fviews}});
    out.progress.advance();
  }
  finish_views(static_sinks, st.statics, ss.static_views);
  finish_views(fish_sinks, st.rig.fisheyes, ss.fisheye_views);
  write_json_file(tdir / "rig_poses.json", rig_poses);
  write_json_file(tdir / "board_corners.json", corners);
  out.session.sequences.push_back(ss);
  out.studio_truth["sequences"].push_back({{"name", seq}, {"kind", "hand_eye"}, {"subject", subject_id(0)}});
}

// The studio calibration take: the large board carried through the volume
// (studio_calibration_world_from_board), nobody else in view; the static ring
// records it. truth/studio_calibration/board_poses.json has the board's pose
// per frame, board_corners.json every corner in every view.
void write_studio_calibration_sequence(const SynthOptions& o, const Studio& st, SessionOut& out) {
  const std::string seq = "studio_calibration";
  const fs::path tdir = out.tmp / "truth" / seq;
  fs::create_directories(tdir);
  st.studio_board.save(out.tmp / "boards/studio_board.json");
  capture::SessionSequence ss = sequence_entry(seq, subject_id(0), storage::SequenceKind::kStudioCalibration,
                                               o.studio_calibration_frames, o.frame_rate_hz);
  ss.calibration_board = "boards/studio_board.json";
  std::vector<ViewSink> sinks = view_sinks(out.tmp, "sequences/" + seq + "/static", st.statics, o);
  json poses = {{"format", "egocap-truth-board-poses"}, {"version", 1}, {"sequence", seq},
                {"board", "boards/studio_board.json"}, {"frames", json::array()}};
  json corners = board_corners_json(seq, "boards/studio_board.json", nullptr);
  ViewOptions vo;
  vo.noise_sigma = o.noise_sigma;
  vo.num_threads = o.num_threads;
  const PosedBody nobody;  // the carrier is out of the picture
  for (int i = 0; i < o.studio_calibration_frames; ++i) {
    const Rigid3 world_from_board = studio_calibration_world_from_board(st.studio_board, o.seed, i);
    poses["frames"].push_back({{"frame", i}, {"time_s", i / o.frame_rate_hz},
                               {"world_from_board", rigid_to_json(world_from_board)}});
    json views = json::object();
    for (size_t c = 0; c < st.statics.size(); ++c) {
      const StaticFrame sf = render_static_view(nobody, st.studio_board, world_from_board, st.statics[c].model,
                                                *st.statics[c].cam_from_world, st.static_backgrounds[c], vo,
                                                stream_seed(o.seed, "sc-static-noise", static_cast<uint64_t>(i), c));
      sinks[c].write(i, sf.image_bgr8);
      views[st.statics[c].name] = corners_json(sf.corners);
      ++out.summary.images_written;
    }
    corners["frames"].push_back({{"frame", i}, {"static_views", views}});
    out.progress.advance();
  }
  finish_views(sinks, st.statics, ss.static_views);
  write_json_file(tdir / "board_poses.json", poses);
  write_json_file(tdir / "board_corners.json", corners);
  out.session.sequences.push_back(ss);
  out.studio_truth["sequences"].push_back({{"name", seq}, {"kind", "studio_calibration"}, {"subject", subject_id(0)}});
}

}  // namespace

SynthSummary synthesize_session(const SynthOptions& o) {
  o.validate();
  const auto keep = [&o](const char* kind) { return o.sequences.empty() || o.sequences.count(kind) > 0; };
  const bool keep_capture = keep("capture"), keep_fisheye_calibration = keep("fisheye_calibration"),
             keep_hand_eye = keep("hand_eye"),
             keep_studio_calibration = keep("studio_calibration") && o.studio_calibration_frames > 0;
  const auto t0 = std::chrono::steady_clock::now();
  const Staging staging = make_staging_folder(o);
  SynthSummary summary;
  try {
    const Studio st = build_studio(o);
    capture::Session session = write_studio_calibration(st, o, staging.tmp);
    write_rig(st, staging.tmp, session);
    const std::vector<BodyModel> bodies = make_subjects(o, session);
    const int64_t total = (keep_capture ? static_cast<int64_t>(o.subjects) * o.frames : 0) +
                          (keep_fisheye_calibration ? o.calibration_frames : 0) +
                          (keep_hand_eye ? o.calibration_frames : 0) +
                          (keep_studio_calibration ? o.studio_calibration_frames : 0);
    Progress progress("synth", total, "frames", o.quiet);
    const std::string motion_name = o.custom_motion ? o.custom_motion_name : o.motion;
    SessionOut out{staging.tmp,
                   std::move(session),
                   studio_truth_json(o, st, bodies),
                   {{"format", "egocap-truth-mocap-set"}, {"version", 1}, {"sequences", json::object()}},
                   progress,
                   summary};
    for (int s = 0; s < (keep_capture ? o.subjects : 0); ++s)
      write_capture_sequence(o, st, s, bodies[s], motion_name, out);
    if (o.calibration_frames > 0) {
      if (keep_fisheye_calibration) write_fisheye_calibration_sequence(o, st, out);
      if (keep_hand_eye) write_hand_eye_sequence(o, st, bodies[0], out);
    }
    if (keep_studio_calibration) write_studio_calibration_sequence(o, st, out);
    progress.finish();
    write_json_file(staging.tmp / "truth/mocap.json", out.mocap_truth);
    write_json_file(staging.tmp / "truth/studio.json", out.studio_truth);
    capture::write_session(out.session, staging.tmp);
    summary.sequences = static_cast<int>(out.session.sequences.size());
    publish(staging);
  } catch (...) {
    std::error_code ec;
    fs::remove_all(staging.tmp, ec);
    throw;
  }
  summary.session_json = staging.target / "session.json";
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

}  // namespace egocap::synth
