#include "capture/session_init.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <map>
#include <regex>
#include <set>
#include <system_error>

#include <fmt/format.h>

#include "core/error.h"
#include "core/frame_source.h"
#include "core/image_io.h"
#include "core/text.h"

namespace egocap::capture {
namespace fs = std::filesystem;

namespace {

const std::set<std::string> kVideoExtensions = {".mp4", ".mov", ".avi", ".mkv", ".m4v"};
// The manifest's name pattern (schemas/session-manifest.schema.json, definitions/name).
const std::regex kNamePattern("^[A-Za-z0-9_.-]+$");

/// One camera's frames in one take, as the folder holds them.
struct FoundView {
  ViewSource source;
  int frames = 0;                 ///< a video: the container's count; stills: last index - first + 1
  int stills_missing = 0;         ///< numbers absent between the first and the last still
  std::optional<double> rate_hz;  ///< a video's stated rate
  fs::path path;                  ///< the video, or the stills' folder
};

std::vector<fs::path> sorted_entries(const fs::path& dir) {
  std::vector<fs::path> out;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) out.push_back(it->path());
  if (ec) throw_input_error(dir.string(), "cannot list the folder: {}", ec.message());
  std::sort(out.begin(), out.end());
  return out;
}

void check_name(const std::string& name, const fs::path& where, const std::string& what) {
  if (!std::regex_match(name, kNamePattern))
    throw_input_error(where.string(), "{} name '{}': expected letters, digits, '_', '.' or '-' only", what, name);
}

/// A folder of numbered stills: its printf pattern, first index and count.
std::optional<FoundView> stills_view(const fs::path& dir) {
  std::map<int, fs::path> by_index;
  std::set<std::string> extensions;
  std::set<size_t> widths;
  bool padded = false;
  for (const fs::path& p : sorted_entries(dir)) {
    if (!is_still_image_file(p)) continue;
    const std::string stem = p.stem().string();
    int index = 0;
    const auto [end, ec] = std::from_chars(stem.data(), stem.data() + stem.size(), index);
    if (stem.empty() || ec != std::errc() || end != stem.data() + stem.size() || index < 0) continue;
    if (!by_index.emplace(index, p).second)
      throw_input_error(p.string(), "a second still numbered {} (also {})", index, by_index.at(index).string());
    extensions.insert(p.extension().string());
    widths.insert(stem.size());
    padded |= stem.size() > 1 && stem[0] == '0';
  }
  if (by_index.empty()) return std::nullopt;
  if (extensions.size() > 1)
    throw_input_error(dir.string(), "stills of {} kinds ({}): expected one extension per camera", extensions.size(),
                      fmt::join(extensions, ", "));
  std::string pattern;
  if (widths.size() == 1 && padded) {
    pattern = fmt::format("%0{}d{}", *widths.begin(), *extensions.begin());
  } else if (!padded) {
    pattern = "%d" + *extensions.begin();
  } else {
    throw_input_error(dir.string(), "stills numbered with {} to {} digits: expected one width (000000.png, 000001.png, ...)",
                      *widths.begin(), *widths.rbegin());
  }
  FoundView v;
  v.path = dir;
  v.source.images = dir / pattern;
  v.source.first_index = by_index.begin()->first;
  v.frames = by_index.rbegin()->first - by_index.begin()->first + 1;
  v.stills_missing = v.frames - static_cast<int>(by_index.size());
  return v;
}

FoundView video_view(const fs::path& file) {
  const VideoInfo info = probe_video(file);
  if (info.frames <= 0) throw_input_error(file.string(), "the video states no frame count (remux it, e.g. ffmpeg -c copy)");
  FoundView v;
  v.path = file;
  v.source.video = file;
  v.frames = info.frames;
  if (info.frame_rate_hz > 0) v.rate_hz = info.frame_rate_hz;
  return v;
}

/// The views under sequences/<take>/<folder>/ (static or fisheye), by camera.
std::map<std::string, FoundView> find_views(const fs::path& dir) {
  std::map<std::string, FoundView> out;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return out;
  for (const fs::path& p : sorted_entries(dir)) {
    std::optional<FoundView> v;
    std::string camera;
    if (fs::is_directory(p, ec)) {
      camera = p.filename().string();
      v = stills_view(p);
    } else if (kVideoExtensions.count(lower_extension(p))) {
      camera = p.stem().string();
      v = video_view(p);
    }
    if (!v) continue;
    check_name(camera, p, "camera");
    if (out.count(camera))
      throw_input_error(p.string(), "camera '{}' has two recordings in one take (also {})", camera,
                        out.at(camera).path.string());
    out.emplace(camera, std::move(*v));
  }
  return out;
}

storage::SequenceKind kind_of_take(const std::string& name) {
  const auto starts = [&](std::string_view prefix) { return name.rfind(prefix, 0) == 0; };
  if (starts("studio_calibration")) return storage::SequenceKind::kStudioCalibration;
  if (starts("fisheye_calibration")) return storage::SequenceKind::kFisheyeCalibration;
  if (starts("hand_eye")) return storage::SequenceKind::kHandEye;
  return storage::SequenceKind::kCapture;
}

std::optional<fs::path> first_existing(const fs::path& dir, const std::string& stem, std::initializer_list<const char*> exts) {
  std::error_code ec;
  for (const char* e : exts)
    if (fs::is_regular_file(dir / (stem + e), ec)) return dir / (stem + e);
  return std::nullopt;
}

/// The take's mocap export: mocap.bvh / mocap.csv, or the one .bvh or .csv it holds.
std::optional<SessionMocap> find_mocap(const fs::path& take) {
  std::vector<fs::path> candidates;
  std::vector<std::string> names;
  for (const fs::path& p : sorted_entries(take)) {
    const std::string ext = lower_extension(p);
    std::error_code ec;
    if ((ext == ".bvh" || ext == ".csv") && fs::is_regular_file(p, ec)) {
      candidates.push_back(p);
      names.push_back(p.filename().string());
    }
  }
  const auto named = std::find_if(candidates.begin(), candidates.end(),
                                  [](const fs::path& p) { return ascii_lower(p.stem().string()) == "mocap"; });
  fs::path file;
  if (named != candidates.end()) {
    file = *named;
  } else if (candidates.size() == 1) {
    file = candidates[0];
  } else if (candidates.size() > 1) {
    throw_input_error(take.string(), "{} mocap exports ({}): name the take's mocap.bvh or mocap.csv", candidates.size(),
                      fmt::join(names, ", "));
  } else {
    return std::nullopt;
  }
  return SessionMocap{file, lower_extension(file) == ".bvh" ? "bvh" : "csv"};
}

std::string path_for_message(const fs::path& p, const fs::path& root) {
  const fs::path r = p.lexically_relative(root);
  return r.empty() ? p.string() : r.generic_string();
}

}  // namespace

void SessionInitOptions::validate() const {
  if (!name.empty()) check_name(name, "--name", "session");
  if (subject.empty()) throw_input_error("--subject", "empty");
  if (split != "train" && split != "validation")
    throw_input_error("--split", "expected train or validation, got '{}'", split);
  if (frame_rate_hz && !(*frame_rate_hz > 0 && std::isfinite(*frame_rate_hz)))
    throw_input_error("--frame-rate", "expected frames per second > 0, got {}", *frame_rate_hz);
  if (fisheye_field_of_view_deg && !(*fisheye_field_of_view_deg > 0 && *fisheye_field_of_view_deg <= 360))
    throw_input_error("--fisheye-fov", "expected a full field of view in (0, 360] degrees, got {}",
                      *fisheye_field_of_view_deg);
}

SessionInit init_session(const fs::path& dir_in, const SessionInitOptions& options) {
  options.validate();
  std::error_code ec;
  if (!fs::is_directory(dir_in, ec)) throw_input_error(dir_in.string(), "no such folder");
  const fs::path root = fs::absolute(dir_in).lexically_normal();
  SessionInit out;
  Session& s = out.session;
  s.root = root;
  s.name = options.name.empty() ? root.filename().string() : options.name;
  check_name(s.name, root, "session (the folder's; --name gives another)");
  s.subjects.push_back({options.subject, options.split});

  const fs::path boards = root / "boards";
  s.board = boards / "rig_board.json";
  if (!fs::is_regular_file(s.board, ec))
    throw_input_error(s.board.string(), "no rig board: the board on the head rig (schemas/board.schema.json) is "
                                        "expected here");
  const fs::path sequences = root / "sequences";
  if (!fs::is_directory(sequences, ec))
    throw_input_error(sequences.string(), "no takes: expected a folder per take (sequences/<take>/static/<camera>.mp4, ...)");

  std::set<std::string> static_names, fisheye_names;
  for (const fs::path& take : sorted_entries(sequences)) {
    if (!fs::is_directory(take, ec)) continue;
    SessionSequence q;
    q.name = take.filename().string();
    check_name(q.name, take, "take");
    q.subject = options.subject;
    q.kind = kind_of_take(q.name);
    std::map<std::string, FoundView> statics = find_views(take / "static");
    std::map<std::string, FoundView> fisheyes = find_views(take / "fisheye");
    if (statics.empty() && fisheyes.empty()) {
      out.missing.push_back(fmt::format("take '{}': no recordings in {}/static/ or {}/fisheye/; left out", q.name,
                                        path_for_message(take, root), path_for_message(take, root)));
      continue;
    }
    for (const auto& [cam, v] : statics)
      if (fisheyes.count(cam))
        throw_input_error(v.path.string(), "camera '{}' is both a static and a fisheye camera of take '{}'", cam, q.name);

    // Frame rate: the videos state it and must agree; stills take the option's.
    std::optional<double> rate;
    fs::path rate_from;
    bool any_video = false, any_stills = false;
    int video_min = 0, video_max = 0, stills_max = 0;
    for (const auto* views : {&statics, &fisheyes})
      for (const auto& [cam, v] : *views) {
        if (v.source.video) {
          video_min = any_video ? std::min(video_min, v.frames) : v.frames;
          video_max = std::max(video_max, v.frames);
          any_video = true;
        } else {
          stills_max = std::max(stills_max, v.frames);
          any_stills = true;
        }
        if (!v.rate_hz) continue;
        if (rate && std::abs(*rate - *v.rate_hz) > 1e-3 * *rate)
          throw_input_error(v.path.string(), "take '{}': {:.3f} frames/s, but {} states {:.3f}: every camera of a take "
                                             "must run at one rate",
                            q.name, *v.rate_hz, rate_from.string(), *rate);
        if (!rate) {
          rate = v.rate_hz;
          rate_from = v.path;
        }
      }
    if (!rate) {
      if (!options.frame_rate_hz)
        throw_input_error(take.string(), "take '{}' is recorded as stills (or videos that state no rate): its frame rate "
                                         "is in no file; pass --frame-rate HZ",
                          q.name);
      rate = options.frame_rate_hz;
    } else if (options.frame_rate_hz && std::abs(*rate - *options.frame_rate_hz) > 1e-3 * *rate) {
      throw_input_error(rate_from.string(), "take '{}': the video states {:.3f} frames/s, --frame-rate says {:.3f}",
                        q.name, *rate, *options.frame_rate_hz);
    }
    q.frame_rate_hz = *rate;
    // A take ends with its shortest video: ingest refuses a video shorter than
    // num_frames, and records missing stills as missing.
    q.num_frames = any_video ? video_min : stills_max;
    if (any_video && video_max != video_min)
      out.missing.push_back(fmt::format(
          "take '{}': its videos have {} to {} frames; the take ends with the shortest ({} frames). If the cameras "
          "did not start together, trim them so that frame 0 is one instant in every camera",
          q.name, video_min, video_max, q.num_frames));
    if (any_video && any_stills && stills_max > q.num_frames)
      out.missing.push_back(fmt::format("take '{}': stills beyond its shortest video's {} frames are not used", q.name,
                                        q.num_frames));
    for (const auto* views : {&statics, &fisheyes})
      for (const auto& [cam, v] : *views)
        if (v.stills_missing > 0)
          out.missing.push_back(fmt::format("take '{}': camera '{}' lacks {} of its {} stills in {}/ (ingest records them "
                                            "missing)",
                                            q.name, cam, v.stills_missing, v.frames, path_for_message(v.path, root)));
    for (const auto& [cam, v] : statics) q.static_views.emplace(cam, v.source);
    for (const auto& [cam, v] : fisheyes) q.fisheye_views.emplace(cam, v.source);

    q.mocap = find_mocap(take);
    if (q.kind == storage::SequenceKind::kCapture && !q.mocap)
      out.missing.push_back(fmt::format("take '{}': no mocap export ({}/mocap.bvh or mocap.csv): annotate has no joints "
                                        "to label it with",
                                        q.name, path_for_message(take, root)));
    if (q.kind != storage::SequenceKind::kCapture) {
      const char* shared = q.kind == storage::SequenceKind::kStudioCalibration ? "studio_board" : "calib_board";
      q.calibration_board = first_existing(take, "board", {".json", ".yaml"});
      if (!q.calibration_board) q.calibration_board = first_existing(boards, shared, {".json", ".yaml"});
      if (!q.calibration_board) {
        out.missing.push_back(fmt::format("take '{}' ({}): no board file ({}/board.json or boards/{}.json); left out",
                                          q.name, to_string(q.kind), path_for_message(take, root), shared));
        continue;
      }
    }
    out.found.push_back(fmt::format("take '{}': {}, {} frames at {:g} frames/s, {} static and {} fisheye views{}{}",
                                    q.name, to_string(q.kind), q.num_frames, q.frame_rate_hz, q.static_views.size(),
                                    q.fisheye_views.size(), any_video ? (any_stills ? ", videos and stills" : ", videos") : ", stills",
                                    q.mocap ? fmt::format(", mocap {}", path_for_message(q.mocap->file, root)) : std::string()));
    for (const auto& [cam, v] : statics) static_names.insert(cam);
    for (const auto& [cam, v] : fisheyes) fisheye_names.insert(cam);
    s.sequences.push_back(std::move(q));
  }
  if (s.sequences.empty())
    throw_input_error(sequences.string(), "no take with recordings: expected sequences/<take>/static/<camera>.mp4 (or "
                                          "<camera>/000000.png, ...)");
  for (const std::string& cam : static_names)
    if (fisheye_names.count(cam))
      throw_input_error(root.string(), "camera '{}' is a static camera in one take and a fisheye camera in another", cam);

  const auto has_take = [&](storage::SequenceKind kind, const std::string& camera = {}) -> const SessionSequence* {
    for (const auto& q : s.sequences)
      if (q.kind == kind && (camera.empty() || q.fisheye_views.count(camera))) return &q;
    return nullptr;
  };

  // The calibrations already made (a rerun after calibrating finds them):
  // where calibrate studio and calibrate rig write by default
  // (calibration/<what>/calibrated/), then the lab's own files.
  const auto calibrated = [&](const char* what, const std::string& stem, std::initializer_list<const char*> exts) {
    const fs::path dir = root / "calibration" / what;
    if (auto p = first_existing(dir / "calibrated", stem, exts)) return p;
    return first_existing(dir, stem, exts);
  };
  std::vector<std::string> uncalibrated;
  for (const std::string& cam : static_names) {
    SessionStaticCamera c{cam, calibrated("static", cam, {".yml", ".yaml", ".xml", ".json"})};
    if (!c.calibration) uncalibrated.push_back(cam);
    s.static_cameras.push_back(c);
  }
  if (!uncalibrated.empty()) {
    if (const SessionSequence* q = has_take(storage::SequenceKind::kStudioCalibration))
      out.missing.push_back(fmt::format("static camera{} {} not calibrated: egocap calibrate studio '{}' --sequence {} "
                                        "--update-session",
                                        uncalibrated.size() > 1 ? "s" : "", fmt::join(uncalibrated, ", "),
                                        root.string(), q->name));
    else
      out.missing.push_back(fmt::format("static camera{} {} not calibrated, and no studio_calibration take: record one "
                                        "(sequences/studio_calibration/, the board of boards/studio_board.json carried "
                                        "through the volume) or put each camera's file in calibration/static/<camera>.yml",
                                        uncalibrated.size() > 1 ? "s" : "", fmt::join(uncalibrated, ", ")));
  }
  for (const std::string& cam : fisheye_names) {
    SessionFisheyeCamera c;
    c.name = cam;
    c.calibration = first_existing(root / "calibration" / "fisheye", cam, {".txt", ".json"});
    c.field_of_view_deg = options.fisheye_field_of_view_deg;
    if (!c.calibration) {
      if (const SessionSequence* q = has_take(storage::SequenceKind::kFisheyeCalibration, cam)) {
        const ViewSource& v = q->fisheye_views.at(cam);
        const fs::path images = v.video ? *v.video : v.images->parent_path();
        out.missing.push_back(fmt::format(
            "fisheye camera '{}' not calibrated: egocap calibrate fisheye --images '{}' --board '{}' --out '{}' "
            "--update-session '{}' --camera {}",
            cam, images.string(), q->calibration_board->string(),
            (root / "calibration" / "fisheye" / (cam + ".txt")).string(), root.string(), cam));
      } else {
        out.missing.push_back(fmt::format("fisheye camera '{}' not calibrated, and no fisheye_calibration take shows it: "
                                          "record one or put its calib_results.txt in calibration/fisheye/{}.txt",
                                          cam, cam));
      }
    }
    s.fisheye_cameras.push_back(c);
  }
  s.rig = calibrated("rig", "rig", {".json"});
  if (!s.rig && !fisheye_names.empty()) {
    if (const SessionSequence* q = has_take(storage::SequenceKind::kHandEye))
      out.missing.push_back(fmt::format("the rig (board -> fisheye cameras) is not calibrated: egocap calibrate rig '{}' "
                                        "--sequence {} --update-session (after the studio and the lenses)",
                                        root.string(), q->name));
    else
      out.missing.push_back("the rig (board -> fisheye cameras) is not calibrated, and no hand_eye take: record one "
                            "(sequences/hand_eye/) or put calibration/rig/rig.json");
  }
  if (!has_take(storage::SequenceKind::kCapture))
    out.missing.push_back("no capture take: every take is a calibration take (named studio_calibration*, "
                          "fisheye_calibration* or hand_eye*)");

  // The manifest must read back as written: the schema and read_session's checks.
  session_from_json(session_to_json(s, root), root, (root / "session.json").string());
  return out;
}

}  // namespace egocap::capture
