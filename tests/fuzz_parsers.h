#pragma once
// One entry per reader of outside data: bytes in, the file parsed the way a
// job reads it, and what was parsed used the way a job first uses it. Each
// entry returns, or throws egocap::InputError; anything else (another
// exception, a crash, a sanitizer report, a hang) is a finding.
//
// Two kinds of callers: the libFuzzer targets (fuzz/fuzz_target.cpp, one
// executable per entry, bench/fuzz.sh) and the CI's fuzz-smoke tier
// (tests/fuzz/, tests/core/camera_io_fuzz_test.cpp,
// tests/annotate/mocap_fuzz_test.cpp: deterministic mutations of the same
// seeds, tests/fuzz_smoke.h). Seeds: fuzz/corpus/<entry name without fuzz_>/,
// real files of each format (fuzz/corpus/README.md says where each comes from).
//
// The readers that take a path get the bytes through a file in a scratch
// folder of this process (scratch_dir(): /dev/shm where it exists, else the
// system's temporary folder); it is removed at exit.

#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "annotate/bvh.h"
#include "annotate/mapping.h"
#include "annotate/mocap.h"
#include "core/png_codec.h"
#include "capture/board.h"
#include "capture/session.h"
#include "core/camera.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/json_io.h"
#include "storage/store.h"
#include "tracker/detections.h"

namespace egocap::fuzz {

namespace fs = std::filesystem;

/// The checkout's fuzz/corpus folder; the caller sets it before the first call
/// (the session and mapping entries read seeds from it once).
inline fs::path& corpus_dir() {
  static fs::path dir;
  return dir;
}

inline std::string read_bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

inline void write_bytes(const fs::path& p, const std::string& bytes) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

/// The seed files of entry `name` (fuzz/corpus/<name>/), in name order.
inline std::vector<std::string> seeds(const std::string& name) {
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(corpus_dir() / name))
    if (e.is_regular_file()) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  std::vector<std::string> out;
  for (const auto& f : files) out.push_back(read_bytes(f));
  return out;
}

namespace detail {
struct Scratch {
  fs::path dir;
  Scratch() {
    const fs::path base = fs::is_directory("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
    dir = base / fmt::format("egocap-fuzz-{}", ::getpid());
    fs::create_directories(dir);
  }
  ~Scratch() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};
}  // namespace detail

inline const fs::path& scratch_dir() {
  static detail::Scratch s;
  return s.dir;
}

/// `bytes` written to the scratch file `name`; its path.
inline fs::path scratch_file(const std::string& name, const std::string& bytes) {
  const fs::path p = scratch_dir() / name;
  write_bytes(p, bytes);
  return p;
}

/// What a job does with a lens or camera: project a ray, unproject the pixel.
inline void use_camera(const CameraModel& model) {
  for (const Vec3& ray : {Vec3(0.1, 0.2, 1.0), Vec3(0, 0, 1), Vec3(1, 0, 0.05)}) {
    const auto uv = project(model, ray);
    if (uv) unproject(model, *uv);
  }
}

// --- mocap ------------------------------------------------------------------

/// Units guessed ("auto", the default: InputError when the body is no human
/// size), then given (cm), as a lab may give them.
inline void fuzz_bvh(const std::string& bytes) {
  try {
    annotate::parse_bvh(bytes, "fuzz.bvh");
  } catch (const InputError&) {
    // no human size in any unit, or a bad file: the given units below still parse it
  }
  annotate::BvhReadOptions cm;
  cm.units = "cm";
  const annotate::Bvh bvh = annotate::parse_bvh(bytes, "fuzz.bvh", cm);
  if (bvh.num_frames > 0) {
    annotate::bvh_forward_kinematics(bvh, 0);
    annotate::bvh_forward_kinematics(bvh, bvh.num_frames - 1);
    const annotate::MocapClip clip(bvh);
    clip.sample(0.5 * (clip.start_s() + clip.end_s()));
  }
}

inline void fuzz_mocap_csv(const std::string& bytes) {
  const annotate::MocapClip clip(annotate::parse_position_csv(bytes, "fuzz.csv"));
  if (clip.num_samples() > 0) clip.sample(0.5 * (clip.start_s() + clip.end_s()));
}

/// A mapping bound to the synth studio's BVH (Captury's joint names) and to
/// CMU's, then the label points of the first frame.
inline void fuzz_mapping(const std::string& bytes) {
  static const std::vector<annotate::MocapClip> clips = [] {
    std::vector<annotate::MocapClip> out;
    for (const auto& [name, units] : {std::pair{"synth_walk.bvh", "mm"}, std::pair{"cmu_01_01_first4.bvh", "cmu"}}) {
      annotate::BvhReadOptions options;
      options.units = units;
      out.emplace_back(annotate::parse_bvh(read_bytes(corpus_dir() / "bvh" / name), name, options));
    }
    return out;
  }();
  const annotate::MocapMapping m =
      annotate::mapping_from_json(read_json_file(scratch_file("mapping.json", bytes)), "mapping.json");
  for (const auto& clip : clips) {
    try {
      const annotate::ResolvedMapping r = annotate::resolve_mapping(m, clip);
      const auto points = clip.sample_index(0);
      annotate::label_points(r, points);
      annotate::body_joint_points(r, points);
      annotate::coincident_labels(r, clip, 1e-3, 4);
    } catch (const InputError&) {
      // the other clip may still fit
    }
  }
}

// --- cameras ----------------------------------------------------------------

inline void fuzz_ocam_txt(const std::string& bytes) {
  use_camera(CameraModel(load_ocam_txt(scratch_file("calib_results.txt", bytes))));
}

inline void fuzz_camera_file(const std::string& name, const std::string& bytes) {
  const CameraCalibration cal = load_camera_file(scratch_file(name, bytes));
  use_camera(cal.model);
}
inline void fuzz_camera_json(const std::string& bytes) { fuzz_camera_file("camera.json", bytes); }
inline void fuzz_camera_yaml(const std::string& bytes) { fuzz_camera_file("camera.yml", bytes); }
inline void fuzz_camera_xml(const std::string& bytes) { fuzz_camera_file("camera.xml", bytes); }

// --- capture ----------------------------------------------------------------

/// A session folder holding every file the seed manifests name (empty files:
/// read_session checks that they exist, not what they hold).
inline const fs::path& session_root() {
  static const fs::path root = [] {
    const fs::path dir = scratch_dir() / "session";
    fs::create_directories(dir);
    std::function<void(const nlohmann::json&)> touch_named_files = [&](const nlohmann::json& j) {
      if (j.is_object() || j.is_array()) {
        for (const auto& v : j) touch_named_files(v);
      } else if (j.is_string()) {
        const std::string s = j.get<std::string>();
        if (s.find('/') != std::string::npos && s.find('%') == std::string::npos && s.find("..") == std::string::npos &&
            s.front() != '/') {
          fs::create_directories((dir / s).parent_path());
          write_bytes(dir / s, "");
        }
      }
    };
    for (const auto& text : seeds("session")) touch_named_files(nlohmann::json::parse(text));
    return dir;
  }();
  return root;
}

inline void fuzz_session(const std::string& bytes) {
  write_bytes(session_root() / "session.json", bytes);
  const capture::Session s = capture::read_session(session_root());
  capture::session_warnings(s);
  capture::session_to_json(s, s.root);
  for (const auto& q : s.sequences) {
    for (const auto* views : {&q.static_views, &q.fisheye_views})
      for (const auto& [cam, view] : *views)
        if (view.images) view.frame_path(static_cast<int>(q.num_frames > 0 ? q.num_frames - 1 : 0));
  }
}

/// What detection and synth ask of a board first.
inline void use_board(const capture::Board& b) {
  capture::Board::from_json(b.to_json(), "round trip");
  b.albedo(b.centre_m().head<2>());
  b.feature_size_m();
  if (b.num_tags() > 0) b.tag_corner_ids(0);
  if (b.max_corner_id() > 0) b.corner_point(b.max_corner_id() - 1);
}

inline void fuzz_board_json(const std::string& bytes) { use_board(capture::Board::load(scratch_file("board.json", bytes))); }
inline void fuzz_board_kalibr_yaml(const std::string& bytes) {
  use_board(capture::Board::load(scratch_file("board.yaml", bytes)));
}

// --- tracker ----------------------------------------------------------------

inline void fuzz_detections(const std::string& name, const std::string& bytes) {
  const fs::path p = scratch_file(name, bytes);
  const tracker::DetectionSet set = tracker::read_detections(p);
  const std::vector<std::string> cams = {"fisheye_left", "fisheye_right"};
  for (const auto& [frame, views] : set.frames) set.for_frame(frame, cams);
  tracker::check_detections(set, p, 1000, cams);
}
inline void fuzz_detections_json(const std::string& bytes) { fuzz_detections("detections.json", bytes); }
inline void fuzz_detections_csv(const std::string& bytes) { fuzz_detections("detections.csv", bytes); }

// --- augment ----------------------------------------------------------------

inline void fuzz_png(const std::string& bytes) {
  cv::Mat out;
  if (decode_png_fast(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), out, "fuzz.png") &&
      !out.empty()) {
    // What augment does next: the pixels are read whole (ASan checks each row).
    uint64_t sum = 0;
    for (int y = 0; y < out.rows; ++y)
      for (size_t x = 0; x < out.cols * out.elemSize(); ++x) sum += out.ptr<uint8_t>(y)[x];
    if (sum > uint64_t{255} * out.total() * out.elemSize()) std::abort();
  }
}

// --- storage ----------------------------------------------------------------

/// The store's JSON columns, as a store written by a crashed job, an older
/// version or another tool may hold them. The first byte picks the column
/// (mod 9), the rest is its text; then the store's readers of that column run,
/// and what a job does with a camera model (core's camera_model_from_json).
inline void fuzz_store_json(const std::string& bytes) {
  struct Db {
    storage::Store store;
    storage::SessionId session;
    storage::SequenceId sequence;
    storage::JobId job;
  };
  static Db db = [] {
    const fs::path path = scratch_dir() / "store.sqlite";
    storage::Store store = storage::Store::open(path);
    const storage::SessionId session = store.upsert_session({"fuzz", "/tmp/fuzz", nlohmann::json{{"name", "fuzz"}}});
    store.upsert_camera({session, "fisheye_left", storage::CameraKind::kFisheye,
                         nlohmann::json{{"model", "pinhole"}, {"width", 64}, {"height", 48}, {"fx", 50}, {"fy", 50},
                                        {"cx", 32}, {"cy", 24}},
                         std::nullopt, Rigid3()});
    const storage::SequenceId seq = store.upsert_sequence({session, std::nullopt, "walk", storage::SequenceKind::kCapture,
                                                           30.0, 1});
    const std::vector<storage::FrameRow> frames = {{seq, 0, 0.0}};
    const storage::FrameId frame = store.upsert_frames(frames).at(0);
    const storage::CameraId cam = *store.find_camera(session, "fisheye_left");
    const storage::JobId job = store.begin_or_resume_job("augment fuzz", nlohmann::json{{"seed", 1}}).id;
    storage::SampleRow sample;
    sample.source_frame = frame;
    sample.source_camera = cam;
    sample.job = job;
    sample.params = nlohmann::json{{"gamma", 1.2}, {"mirror", false}};
    sample.image_path = "s/000000.png";
    sample.width_px = 64;
    sample.height_px = 48;
    const std::vector<storage::SampleRow> samples = {sample};
    store.upsert_samples(samples);
    storage::BodyPoseRow pose;
    pose.frame = frame;
    pose.settings = nlohmann::json{{"iterations", 200}};
    const std::vector<storage::BodyPoseRow> poses = {pose};
    store.upsert_body_poses(poses);
    storage::MocapRegistrationRow registration;
    registration.sequence = seq;
    registration.samples_used = 30;
    registration.mocap_source = "walk/mocap.bvh";
    registration.result = nlohmann::json{{"offset_s", 0.0}};
    registration.settings = nlohmann::json{{"units", "mm"}};
    store.upsert_mocap_registration(registration);
    store.exec("PRAGMA synchronous = OFF");
    return Db{std::move(store), session, seq, job};
  }();
  if (bytes.empty()) return;
  static const char* const kColumns[] = {
      "sessions SET manifest_json",  "cameras SET model_json",       "cameras SET rig_from_camera_json",
      "jobs SET params_json",        "samples SET params_json",      "body_poses SET theta_json",
      "body_poses SET settings_json", "mocap_registrations SET result_json",
      "mocap_registrations SET settings_json"};
  // Every column back to a valid value first: each input stands alone.
  db.store.exec(R"(UPDATE sessions SET manifest_json = '{"name":"fuzz"}';
    UPDATE cameras SET model_json = '{"model":"pinhole","width":64,"height":48,"fx":50,"fy":50,"cx":32,"cy":24}',
      rig_from_camera_json = '{"rotation_wxyz":[1,0,0,0],"translation_m":[0,0,0]}';
    UPDATE jobs SET params_json = '{"seed":1}';
    UPDATE samples SET params_json = '{"gamma":1.2,"mirror":false}';
    UPDATE body_poses SET settings_json = '{"iterations":200}',
      theta_json = '[0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0]';
    UPDATE mocap_registrations SET result_json = '{"offset_s":0}', settings_json = '{"units":"mm"}';)");
  const auto head = static_cast<unsigned char>(bytes[0]);
  const int column = (head & 0x7f) % 9;
  std::string hex;
  hex.reserve(2 * bytes.size());
  for (size_t i = 1; i < bytes.size(); ++i) hex += fmt::format("{:02x}", static_cast<unsigned char>(bytes[i]));
  // The columns' CHECKs (json_valid, 37 angles) hold for whatever the store
  // writes; with the top bit set they are off, as in a store that another
  // tool or a damaged file wrote.
  db.store.exec((head & 0x80) ? "PRAGMA ignore_check_constraints = ON" : "PRAGMA ignore_check_constraints = OFF");
  try {
    db.store.exec(fmt::format("UPDATE {} = CAST(X'{}' AS TEXT)", kColumns[column], hex));
  } catch (const Error&) {
    return;  // a CHECK refused the text: the store cannot hold it
  }
  switch (column) {
    case 0:
      db.store.sessions();
      db.store.get_session(db.session);
      break;
    case 1:
    case 2:
      for (const auto& c : db.store.cameras(db.session)) use_camera(camera_model_from_json(c.row.model, "stored model"));
      break;
    case 3:  // a resume compares the stored parameters with the command's
      db.store.begin_or_resume_job("augment fuzz", db.store.get_job(db.job).params);
      break;
    case 4:
      db.store.samples(db.job);
      break;
    case 5:
    case 6:
      db.store.body_poses(db.sequence);
      break;
    default:
      db.store.mocap_registration(db.sequence);
  }
}

}  // namespace egocap::fuzz
