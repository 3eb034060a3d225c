#include "capture/session_preflight.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <map>
#include <thread>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "capture/board.h"
#include "capture/detect.h"
#include "capture/fisheye_images.h"
#include "capture/session.h"
#include "capture/track.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/image_circle.h"
#include "core/progress.h"

namespace egocap::capture {
namespace {

namespace fs = std::filesystem;

constexpr int kRings = 6, kSectors = 12;

/// `n` frame indices spread over [0, frames) (centres of n equal parts).
std::vector<int> spread(int frames, int n) {
  std::vector<int> out;
  n = std::min(n, frames);
  for (int k = 0; k < n; ++k) out.push_back(static_cast<int>((2LL * k + 1) * frames / (2LL * n)));
  return out;
}

}  // namespace

void PreflightOptions::validate() const {
  if (board_stride < 1) throw_input_error("qc session", "--board-stride must be >= 1, got {}", board_stride);
  if (max_lens_frames < 1) throw_input_error("qc session", "--lens-frames must be >= 1, got {}", max_lens_frames);
  if (min_board_corners < 1) throw_input_error("qc session", "min_board_corners must be >= 1, got {}", min_board_corners);
  if (!(min_two_view_fraction >= 0 && min_two_view_fraction <= 1))
    throw_input_error("qc session", "min_two_view_fraction must be in [0, 1], got {}", min_two_view_fraction);
  if (!(min_lens_coverage >= 0 && min_lens_coverage <= 1))
    throw_input_error("qc session", "min_lens_coverage must be in [0, 1], got {}", min_lens_coverage);
  if (threads < 1) throw_input_error("qc session", "threads must be >= 1, got {}", threads);
}

PreflightReport preflight_session(const fs::path& path, const PreflightOptions& o) {
  o.validate();
  const Session s = read_session(path);
  PreflightReport r;
  r.session = s.name;
  for (const auto& w : session_warnings(s)) r.problems.push_back(w);

  // Calibration files.
  std::map<std::string, std::pair<int, int>> sizes;  // camera -> its model's image size
  std::map<std::string, CameraModel> fisheye_models;
  const auto check_file = [&](const std::string& camera, const std::optional<fs::path>& file, bool fisheye) {
    CameraFilePreflight c{camera, file ? file->string() : "", fisheye, false, 0, 0, ""};
    if (!file) {
      c.message = fmt::format("camera '{}' has no calibration file yet (egocap calibrate {} ... --update-session)", camera,
                              fisheye ? "fisheye" : "studio");
      r.problems.push_back(c.message);
    } else {
      try {
        const CameraCalibration cal = load_camera_file(*file);
        c.width_px = image_width(cal.model), c.height_px = image_height(cal.model);
        c.readable = true;
        sizes[camera] = {c.width_px, c.height_px};
        if (fisheye) fisheye_models.emplace(camera, cal.model);
        if (!fisheye && !cal.cam_from_world) {
          c.message = fmt::format("{}: camera '{}': no pose in the studio (cam_from_world)", file->string(), camera);
          r.problems.push_back(c.message);
        }
      } catch (const Error& e) {
        c.message = e.what();
        r.problems.push_back(fmt::format("camera '{}': its calibration does not read: {}", camera, e.what()));
      }
    }
    r.camera_files.push_back(std::move(c));
  };
  for (const auto& c : s.static_cameras) check_file(c.name, c.calibration, false);
  for (const auto& c : s.fisheye_cameras) check_file(c.name, c.calibration, true);

  // Frames: every one present; the sampled ones decode at the camera's size.
  int64_t total_views = 0;
  for (const auto& q : s.sequences) total_views += static_cast<int64_t>(q.static_views.size() + q.fisheye_views.size());
  Progress progress("qc session: frames", total_views, "views", o.quiet);
  for (const auto& q : s.sequences) {
    const auto check_view = [&](const std::string& camera, const ViewSource& v, bool fisheye) {
      ViewPreflight p{q.name, camera, fisheye, q.num_frames, 0, {}, 0, 0, 0, 0};
      FrameReader reader(v);
      for (int i = 0; i < q.num_frames; ++i) {
        if (reader.probe(i) == storage::ImageStatus::kOk) {
          ++p.present;
        } else if (p.missing.size() < 10) {
          p.missing.push_back(i);
        }
      }
      if (p.present < p.frames)
        r.problems.push_back(fmt::format("sequence '{}', camera '{}': {} of {} frames missing (first: {}{}) ({})", q.name,
                                         camera, p.frames - p.present, p.frames, fmt::join(p.missing, ", "),
                                         p.frames - p.present > static_cast<int>(p.missing.size()) ? ", ..." : "",
                                         v.video ? v.video->string() : v.images->string()));
      for (const int i : spread(q.num_frames, 3)) {
        storage::ImageStatus status{};
        std::string message;
        const cv::Mat image = reader.read(i, &status, &message);
        if (status == storage::ImageStatus::kMissing) continue;  // counted above
        if (image.empty()) {
          ++p.undecodable;
          r.problems.push_back(fmt::format("sequence '{}', camera '{}': frame {} does not decode: {}", q.name, camera, i,
                                           message));
          continue;
        }
        ++p.decoded;
        if (p.width_px == 0) p.width_px = image.cols, p.height_px = image.rows;
        const auto size = sizes.find(camera);
        if (size != sizes.end() && (size->second.first != image.cols || size->second.second != image.rows) &&
            p.decoded == 1)
          r.problems.push_back(fmt::format("sequence '{}', camera '{}': frames are {}x{} but its calibration is for {}x{}",
                                           q.name, camera, image.cols, image.rows, size->second.first,
                                           size->second.second));
      }
      r.views.push_back(std::move(p));
      progress.advance(1);
    };
    for (const auto& [camera, v] : q.static_views) check_view(camera, v, false);
    for (const auto& [camera, v] : q.fisheye_views) check_view(camera, v, true);
  }
  progress.finish();

  // The rig's board in the static views of the capture sequences.
  const Board board = Board::load(s.board);
  for (const auto& q : s.sequences) {
    if (q.kind != storage::SequenceKind::kCapture || q.static_views.empty() || q.num_frames <= 0) continue;
    BoardPreflight b;
    b.sequence = q.name;
    std::vector<std::string> cams;
    std::vector<FrameReader> readers;
    std::vector<BoardDetector> detectors;
    for (const auto& [camera, v] : q.static_views) {
      cams.push_back(camera);
      readers.emplace_back(v);
      detectors.emplace_back(board);
    }
    std::vector<int> seen(cams.size(), 0);
    const int n = (q.num_frames + o.board_stride - 1) / o.board_stride;
    Progress bp("qc session: board in " + q.name, n, "frames", o.quiet);
    for (int i = 0; i < q.num_frames; i += o.board_stride) {
      std::vector<cv::Mat> images(cams.size());
      for (size_t c = 0; c < cams.size(); ++c) {
        storage::ImageStatus status{};
        images[c] = readers[c].read(i, &status);
      }
      const auto obs = detect_parallel(detectors, images, o.threads);
      int views = 0;
      for (size_t c = 0; c < obs.size(); ++c)
        if (static_cast<int>(obs[c].corners.size()) >= o.min_board_corners) ++views, ++seen[c];
      ++b.frames_sampled;
      if (views >= 2) {
        ++b.frames_two_views;
      } else if (b.frames_under_two.size() < 20) {
        b.frames_under_two.push_back(i);
      }
      bp.advance(1);
    }
    bp.finish();
    for (size_t c = 0; c < cams.size(); ++c) b.frames_per_camera.emplace_back(cams[c], seen[c]);
    if (b.two_view_fraction() < o.min_two_view_fraction)
      r.problems.push_back(fmt::format("sequence '{}': the rig's board is seen by 2 or more static cameras in {} of {} "
                                       "sampled frames ({:.0f} %, below {:.0f} %; first without: {})",
                                       q.name, b.frames_two_views, b.frames_sampled, 100 * b.two_view_fraction(),
                                       100 * o.min_two_view_fraction, fmt::join(b.frames_under_two, ", ")));
    r.boards.push_back(std::move(b));
  }

  // The lenses' calibration coverage.
  for (const auto& cam : s.fisheye_cameras) {
    const SessionSequence* calib = nullptr;
    for (const auto& q : s.sequences)
      if (q.kind == storage::SequenceKind::kFisheyeCalibration && q.fisheye_views.count(cam.name) && q.num_frames > 0 &&
          q.calibration_board) {
        calib = &q;
        break;
      }
    if (!calib) {
      r.problems.push_back(fmt::format("fisheye camera '{}': no fisheye_calibration sequence in the session: its lens's "
                                       "calibration coverage cannot be checked",
                                       cam.name));
      continue;
    }
    const Board calib_board = Board::load(*calib->calibration_board);
    LensPreflight l;
    l.camera = cam.name;
    l.sequence = calib->name;
    FrameReader reader(calib->fisheye_views.at(cam.name));
    std::vector<CalibrationFrame> frames;
    ImageCircleMeter meter;
    for (const int i : spread(calib->num_frames, o.max_lens_frames)) {
      storage::ImageStatus status{};
      const cv::Mat image = reader.read(i, &status);
      if (image.empty()) continue;
      meter.add(image, reader.path_of(i));
      frames.push_back({reader.path_of(i), to_grey8(image)});
    }
    l.frames_checked = static_cast<int>(frames.size());
    std::vector<BoardObservation> obs(frames.size());
    std::atomic<size_t> next{0};
    std::vector<std::thread> pool;
    for (int t = 0; t < o.threads; ++t)
      pool.emplace_back([&] {
        for (size_t i = next++; i < frames.size(); i = next++) obs[i] = detect_calibration_board(frames[i], calib_board);
      });
    for (auto& t : pool) t.join();
    if (frames.empty()) {
      r.problems.push_back(fmt::format("fisheye camera '{}': no frame of sequence '{}' decodes", cam.name, calib->name));
      r.lenses.push_back(l);
      continue;
    }
    // The circle the cells divide.
    Vec2 centre(frames[0].gray.cols / 2.0 - 0.5, frames[0].gray.rows / 2.0 - 0.5);
    double radius = std::min(frames[0].gray.cols, frames[0].gray.rows) / 2.0;
    l.circle_source = "image";
    if (const auto m = meter.measure(); m.circle) {
      centre = m.circle->centre_px, radius = m.circle->radius_px, l.circle_source = "measured";
    } else if (const auto it = fisheye_models.find(cam.name); it != fisheye_models.end()) {
      if (const auto* oc = std::get_if<OCamCamera>(&it->second); oc && oc->image_circle)
        centre = oc->image_circle->centre_px, radius = oc->image_circle->radius_px, l.circle_source = "lens file";
    }
    l.circle_radius_px = radius;
    std::array<bool, kRings * kSectors> cells{};
    for (const auto& b : obs) {
      if (b.corners_px.empty()) continue;
      ++l.frames_with_board;
      for (const auto& uv : b.corners_px) {
        ++l.corners;
        const Vec2 d = uv - centre;
        const double rf = d.norm() / radius;
        l.max_radius_fraction = std::max(l.max_radius_fraction, rf);
        if (rf >= 1) continue;
        const int ring = std::min(kRings - 1, static_cast<int>(rf * kRings));
        const double a = std::atan2(d.y(), d.x()) + kPi;  // [0, 2π]
        const int sector = std::min(kSectors - 1, static_cast<int>(a / (2 * kPi) * kSectors));
        cells[static_cast<size_t>(ring * kSectors + sector)] = true;
      }
    }
    int covered = 0, outer = 0;
    for (int ring = 0; ring < kRings; ++ring)
      for (int sector = 0; sector < kSectors; ++sector)
        if (cells[static_cast<size_t>(ring * kSectors + sector)]) {
          ++covered;
          outer += ring >= kRings - 2;
        }
    l.coverage = static_cast<double>(covered) / (kRings * kSectors);
    l.outer_coverage = static_cast<double>(outer) / (2 * kSectors);
    if (l.frames_with_board == 0)
      r.problems.push_back(fmt::format("fisheye camera '{}': the calibration board is found in none of the {} frames "
                                       "checked of sequence '{}'",
                                       cam.name, l.frames_checked, calib->name));
    else if (l.coverage < o.min_lens_coverage)
      r.problems.push_back(fmt::format("fisheye camera '{}': the calibration board's corners cover {:.0f} % of the lens's "
                                       "field of view (below {:.0f} %; the outer rings {:.0f} %): record more views "
                                       "towards the rim",
                                       cam.name, 100 * l.coverage, 100 * o.min_lens_coverage, 100 * l.outer_coverage));
    r.lenses.push_back(std::move(l));
  }
  return r;
}

nlohmann::json PreflightReport::to_json() const {
  nlohmann::json files = nlohmann::json::array(), views_j = nlohmann::json::array(), boards_j = nlohmann::json::array(),
                 lenses_j = nlohmann::json::array();
  for (const auto& c : camera_files)
    files.push_back({{"camera", c.camera}, {"file", c.file}, {"fisheye", c.fisheye}, {"readable", c.readable},
                     {"width_px", c.width_px}, {"height_px", c.height_px}, {"message", c.message}});
  for (const auto& v : views)
    views_j.push_back({{"sequence", v.sequence}, {"camera", v.camera}, {"fisheye", v.fisheye}, {"frames", v.frames},
                       {"present", v.present}, {"missing_first", v.missing}, {"decoded", v.decoded},
                       {"undecodable", v.undecodable}, {"width_px", v.width_px}, {"height_px", v.height_px}});
  for (const auto& b : boards) {
    nlohmann::json per = nlohmann::json::object();
    for (const auto& [cam, n] : b.frames_per_camera) per[cam] = n;
    boards_j.push_back({{"sequence", b.sequence}, {"frames_sampled", b.frames_sampled},
                        {"frames_two_views", b.frames_two_views}, {"two_view_fraction", b.two_view_fraction()},
                        {"frames_per_camera", per}, {"frames_under_two", b.frames_under_two}});
  }
  for (const auto& l : lenses)
    lenses_j.push_back({{"camera", l.camera}, {"sequence", l.sequence}, {"frames_checked", l.frames_checked},
                        {"frames_with_board", l.frames_with_board}, {"corners", l.corners},
                        {"circle_source", l.circle_source}, {"circle_radius_px", l.circle_radius_px},
                        {"coverage", l.coverage}, {"outer_coverage", l.outer_coverage},
                        {"max_radius_fraction", l.max_radius_fraction}});
  return {{"format", "egocap-session-preflight"}, {"version", 1}, {"session", session}, {"ok", ok()},
          {"camera_files", files}, {"views", views_j}, {"boards", boards_j}, {"lenses", lenses_j}, {"problems", problems}};
}

std::string PreflightReport::text() const {
  std::string out = fmt::format("session {}\n", session);
  int readable = 0;
  for (const auto& c : camera_files) readable += c.readable;
  out += fmt::format("  calibration files: {} of {} read\n", readable, camera_files.size());
  int64_t frames = 0, present = 0;
  for (const auto& v : views) frames += v.frames, present += v.present;
  out += fmt::format("  frames: {} of {} present over {} views\n", present, frames, views.size());
  for (const auto& b : boards) {
    std::string per;
    for (const auto& [cam, n] : b.frames_per_camera) per += fmt::format(" {} {}", cam, n);
    out += fmt::format("  board in '{}': seen by >= 2 static cameras in {} of {} sampled frames ({:.0f} %); per camera:{}\n",
                       b.sequence, b.frames_two_views, b.frames_sampled, 100 * b.two_view_fraction(), per);
  }
  for (const auto& l : lenses)
    out += fmt::format("  lens '{}' ('{}'): board in {} of {} frames, {} corners; {:.0f} % of the field of view covered, "
                       "outer rings {:.0f} %, corners out to {:.2f} of the image circle (r = {:.0f} px, {})\n",
                       l.camera, l.sequence, l.frames_with_board, l.frames_checked, l.corners, 100 * l.coverage,
                       100 * l.outer_coverage, l.max_radius_fraction, l.circle_radius_px, l.circle_source);
  if (problems.empty()) {
    out += "  no problem found\n";
  } else {
    out += fmt::format("  {} problem(s):\n", problems.size());
    for (const auto& p : problems) out += "    " + p + "\n";
  }
  return out;
}

}  // namespace egocap::capture
