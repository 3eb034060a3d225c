#include "capture/track.h"

#include <algorithm>
#include <cmath>
#include <thread>

#include "capture/board_type.h"
#include "capture/rig.h"
#include "core/error.h"

namespace egocap::capture {
namespace fs = std::filesystem;

FrameReader::FrameReader(const ViewSource& source)
    : source_(source.images ? FrameSource::image_sequence(*source.images, source.first_index)
                            : FrameSource::video(source.video.value_or(fs::path()))) {}

storage::ImageStatus to_image_status(FrameStatus status) {
  switch (status) {
    case FrameStatus::kOk: return storage::ImageStatus::kOk;
    case FrameStatus::kMissing: return storage::ImageStatus::kMissing;
    case FrameStatus::kUnreadable: return storage::ImageStatus::kUnreadable;
  }
  return storage::ImageStatus::kUnreadable;
}

bool FrameReader::read_into(int frame, cv::Mat& image, storage::ImageStatus* status, std::string* message) {
  FrameStatus s = FrameStatus::kOk;
  const bool ok = source_.read_into(frame, image, &s, message);
  *status = to_image_status(s);
  return ok;
}

storage::ImageStatus FrameReader::probe(int frame) { return to_image_status(source_.probe(frame)); }

cv::Mat FrameReader::read(int frame, storage::ImageStatus* status, std::string* message) {
  FrameStatus s = FrameStatus::kOk;
  cv::Mat m = source_.read(frame, &s, message);
  *status = to_image_status(s);
  return m;
}

Rigid3 session_board_from_rig(const Session& session) {
  if (!session.rig) return Rigid3::identity();
  return load_rig(*session.rig).board_from_rig();
}

void TrackOptions::validate(const std::string& where) const {
  detector.validate(where + ": detector");
  pose.validate(where + ": pose");
  guided.validate(where + ": guided");
  if (!(roi_margin_frac >= 0)) throw_input_error(where, "roi_margin_frac: expected >= 0, got {}", roi_margin_frac);
  if (roi_margin_px < 0) throw_input_error(where, "roi_margin_px: expected >= 0, got {}", roi_margin_px);
  if (roi_max_age_frames < 1) throw_input_error(where, "roi_max_age_frames: expected >= 1, got {}", roi_max_age_frames);
  if (guided_min_corners < 1) throw_input_error(where, "guided_min_corners: expected >= 1, got {}", guided_min_corners);
  if (!(guided_max_residual_px > 0))
    throw_input_error(where, "guided_max_residual_px: expected > 0, got {}", guided_max_residual_px);
  if (detection_threads < 1) throw_input_error(where, "detection_threads: expected >= 1, got {}", detection_threads);
  if (restart_every_frames < 0)
    throw_input_error(where, "restart_every_frames: expected >= 0 (0: never), got {}", restart_every_frames);
}

RigTracker::RigTracker(const Session& session, const std::string& sequence, TrackOptions options)
    : board_(Board::load(session.board)), options_(options) {
  options_.validate();
  require_unambiguous_origin(board_, session.board.string(), "rig pose tracking (the static views must agree on the rig board's frame)");
  const SessionSequence* seq = session.find_sequence(sequence);
  if (!seq) throw_input_error(session.root.string(), "no sequence '{}' in the session", sequence);
  num_frames_ = seq->num_frames;
  for (const auto& [cam, src] : seq->static_views) {
    const SessionStaticCamera* c = session.find_static_camera(cam);
    if (!c)
      throw_input_error(session.root.string(), "sequence '{}': view '{}' has no calibration in /static_cameras",
                        sequence, cam);
    views_.push_back(load_static_view(cam, require_calibration(session, *c)));
    readers_.emplace_back(src);
    detectors_.emplace_back(board_, options_.detector);
  }
  if (views_.empty()) throw_input_error(session.root.string(), "sequence '{}' has no static views", sequence);
  board_from_rig_ = session_board_from_rig(session);
  rig_from_board_ = board_from_rig_.inverse();
}

cv::Rect predict_board_roi(const Board& board, const StaticView& view, const Rigid3& world_from_board,
                           double margin_frac, int margin_px) {
  const Rigid3 cam_from_board = view.cam_from_world * world_from_board;
  const cv::Rect image(0, 0, view.camera.width, view.camera.height);
  // Camera centre in the board frame: z < 0 is the printed side (board z points into it).
  if (cam_from_board.inverse().translation.z() >= 0) return {};
  const Vec2 lo = board.min_xy_m(), hi = board.max_xy_m();
  double u0 = 1e18, v0 = 1e18, u1 = -1e18, v1 = -1e18;
  for (const Vec2& c : {lo, Vec2(hi.x(), lo.y()), hi, Vec2(lo.x(), hi.y())}) {
    const Vec3 p = cam_from_board * Vec3(c.x(), c.y(), 0);
    const auto uv = p.z() > 0 ? view.camera.project(p) : std::nullopt;
    if (!uv) return image;
    u0 = std::min(u0, uv->x()), v0 = std::min(v0, uv->y()), u1 = std::max(u1, uv->x()), v1 = std::max(v1, uv->y());
  }
  const double mu = margin_frac * (u1 - u0) + margin_px, mv = margin_frac * (v1 - v0) + margin_px;
  const double x0 = std::clamp(u0 - mu, -1.0, image.width + 1.0), x1 = std::clamp(u1 + mu, -1.0, image.width + 1.0);
  const double y0 = std::clamp(v0 - mv, -1.0, image.height + 1.0), y1 = std::clamp(v1 + mv, -1.0, image.height + 1.0);
  const cv::Rect r(static_cast<int>(std::floor(x0)), static_cast<int>(std::floor(y0)),
                   static_cast<int>(std::ceil(x1 - x0)), static_cast<int>(std::ceil(y1 - y0)));
  return r & image;
}

namespace {

/// Runs f(v) for v in [0, n) on `threads` threads (at least one, the caller's
/// among them), view v on thread v mod threads: each view's reader and
/// detector stay on one thread within a call.
template <typename F>
void for_each_view_parallel(size_t n, int threads, F&& f) {
  const size_t n_threads = static_cast<size_t>(std::max(1, threads));
  const auto work = [&](size_t start) {
    for (size_t v = start; v < n; v += n_threads) f(v);
  };
  std::vector<std::thread> pool;
  for (size_t t = 1; t < n_threads; ++t) pool.emplace_back(work, t);
  work(0);
  for (auto& t : pool) t.join();
}

}  // namespace

std::vector<ViewObservations> detect_parallel(std::vector<BoardDetector>& detectors,
                                              const std::vector<cv::Mat>& images, int threads,
                                              const std::vector<cv::Rect>* rois) {
  std::vector<ViewObservations> obs(images.size());
  for_each_view_parallel(images.size(), threads, [&](size_t v) {
    obs[v].view = static_cast<int>(v);
    if (images[v].empty()) return;
    if (!rois) {
      obs[v].corners = detectors[v].detect(images[v]).corners;
    } else if (v < rois->size() && !(*rois)[v].empty()) {
      obs[v].corners = detectors[v].detect(images[v], (*rois)[v]).corners;
    }
  });
  return obs;
}

Rigid3 RigTracker::extrapolated_pose(int frame) const {
  const int gap = last_pose_frame_ - prev_pose_frame_;
  if (prev_pose_frame_ < 0 || gap < 1 || gap > options_.roi_max_age_frames) return last_world_from_board_;
  // Constant velocity of the board centre and constant angular velocity.
  const double k = static_cast<double>(frame - last_pose_frame_) / gap;
  const Vec3 centre = board_.centre_m();
  const Vec3 c_last = last_world_from_board_ * centre, c_prev = prev_world_from_board_ * centre;
  const Eigen::AngleAxisd w(last_world_from_board_.rotation * prev_world_from_board_.rotation.inverse());
  const Eigen::Quaterniond r(Eigen::AngleAxisd(k * w.angle(), w.axis()) * last_world_from_board_.rotation);
  const Vec3 c = c_last + k * (c_last - c_prev);
  return Rigid3(r, c - r.normalized() * centre);
}

std::vector<ViewObservations> RigTracker::detect_views(const std::vector<cv::Mat>& images,
                                                       const std::vector<cv::Rect>* rois) {
  return detect_parallel(detectors_, images, options_.detection_threads, rois);
}

std::vector<PredictedCorner> predict_board_corners(const Board& board, const StaticView& view,
                                                   const Rigid3& world_from_board) {
  std::vector<PredictedCorner> out;
  if (!board_type_info(board.type()).saddle_corners) return out;
  const Rigid3 cam_from_board = view.cam_from_world * world_from_board;
  if (cam_from_board.inverse().translation.z() >= 0) return out;  // the back of the board (z points into it)
  const double h = 0.5 * board.spec().square_size_m;
  const auto project = [&](const Vec3& p_board) -> std::optional<Vec2> {
    const Vec3 p = cam_from_board * p_board;
    if (!(p.z() > 0)) return std::nullopt;
    return view.camera.project(p);
  };
  const auto& ids = board.corner_ids();
  const auto& pts = board.corner_points();
  for (size_t k = 0; k < ids.size(); ++k) {
    const auto c = project(pts[k]);
    const auto xp = project(pts[k] + Vec3(h, 0, 0)), xm = project(pts[k] - Vec3(h, 0, 0));
    const auto yp = project(pts[k] + Vec3(0, h, 0)), ym = project(pts[k] - Vec3(0, h, 0));
    if (!c || !xp || !xm || !yp || !ym) continue;
    out.push_back({ids[k], *c, *xp - *xm, *yp - *ym});
  }
  return out;
}

std::vector<ViewObservations> guided_view_corners(const Board& board, const std::vector<StaticView>& views,
                                                  const std::vector<cv::Mat>& images, const Rigid3& world_from_board,
                                                  const std::vector<int>& targets, const GuidedCornerOptions& options,
                                                  int min_corners, GuidedCornerStats* stats) {
  std::vector<ViewObservations> out;
  GuidedCornerStats total;
  for (int v : targets) {
    if (v < 0 || v >= static_cast<int>(views.size()) || v >= static_cast<int>(images.size()) ||
        images[static_cast<size_t>(v)].empty())
      continue;
    const cv::Mat& image = images[static_cast<size_t>(v)];
    std::vector<PredictedCorner> pred = predict_board_corners(board, views[static_cast<size_t>(v)], world_from_board);
    if (pred.empty()) continue;
    // Convert only the predicted board's box (with room for the refinement's samples).
    double u0 = 1e18, v0 = 1e18, u1 = -1e18, v1 = -1e18, step = 0;
    for (const auto& p : pred) {
      u0 = std::min(u0, p.uv_px.x()), v0 = std::min(v0, p.uv_px.y());
      u1 = std::max(u1, p.uv_px.x()), v1 = std::max(v1, p.uv_px.y());
      step = std::max({step, p.step_x_px.norm(), p.step_y_px.norm()});
    }
    const double m = 2 * step + 12;
    const cv::Rect2d box(u0 - m, v0 - m, u1 - u0 + 2 * m, v1 - v0 + 2 * m);
    if (!(box.width < 4.0 * (image.cols + image.rows))) continue;  // a prediction far off the image (or NaN)
    const cv::Rect roi = cv::Rect(static_cast<int>(std::floor(box.x)), static_cast<int>(std::floor(box.y)),
                                  static_cast<int>(std::ceil(box.width)), static_cast<int>(std::ceil(box.height))) &
                         cv::Rect(0, 0, image.cols, image.rows);
    if (roi.width < 8 || roi.height < 8) continue;
    const cv::Mat grey = to_grey8(image(roi));
    const Vec2 offset(roi.x, roi.y);
    for (auto& p : pred) p.uv_px -= offset;
    GuidedCornerStats st;
    ViewObservations o;
    o.view = v;
    o.corners = refine_predicted_corners(grey, board, pred, options, &st);
    for (auto& c : o.corners) c.uv_px += offset;
    total.predicted += st.predicted, total.too_small += st.too_small, total.outside += st.outside;
    total.shifted += st.shifted, total.low_contrast += st.low_contrast, total.asymmetric += st.asymmetric;
    total.accepted += st.accepted;
    if (static_cast<int>(o.corners.size()) >= std::max(1, min_corners)) out.push_back(std::move(o));
  }
  if (stats) *stats = total;
  return out;
}

namespace {

bool solved(const FramePose& p) { return storage::is_solved(p.status); }

bool contains(const std::vector<std::string>& v, const std::string& s) {
  return std::find(v.begin(), v.end(), s) != v.end();
}

}  // namespace

FramePose solve_with_guided_corners(const Board& board, const std::vector<StaticView>& views,
                                    const std::vector<cv::Mat>& images, const std::vector<ViewObservations>& detected,
                                    const FramePose& detected_pose, const Rigid3& prediction,
                                    const Rigid3& board_from_rig, const TrackOptions& options,
                                    std::vector<ViewObservations>* used_observations,
                                    std::vector<std::string>* guided_views) {
  FramePose best = detected_pose;
  std::vector<ViewObservations> best_obs = detected;
  std::vector<std::string> best_guided;
  Rigid3 pred = prediction;
  const auto name = [&](int v) -> const std::string& { return views[static_cast<size_t>(v)].name; };
  for (int round = 0; round < 2; ++round) {
    // Views whose own detection the solve uses keep it; every other view is predicted.
    std::vector<ViewObservations> obs;
    std::vector<int> targets;
    for (int v = 0; v < static_cast<int>(views.size()); ++v) {
      const auto it = std::find_if(detected.begin(), detected.end(),
                                   [&](const ViewObservations& o) { return o.view == v && !o.corners.empty(); });
      if (it != detected.end() && solved(detected_pose) && contains(detected_pose.views_used, name(v))) obs.push_back(*it);
      else targets.push_back(v);
    }
    std::vector<ViewObservations> guided =
        guided_view_corners(board, views, images, pred, targets, options.guided, options.guided_min_corners);
    if (guided.empty()) break;
    // A rejected detection stays a candidate where the prediction found nothing.
    for (int v : targets) {
      const bool has_guided = std::any_of(guided.begin(), guided.end(), [&](const ViewObservations& o) { return o.view == v; });
      const auto it = std::find_if(detected.begin(), detected.end(),
                                   [&](const ViewObservations& o) { return o.view == v && !o.corners.empty(); });
      if (!has_guided && it != detected.end()) obs.push_back(*it);
    }
    const size_t first_guided = obs.size();
    for (auto& g : guided) obs.push_back(std::move(g));
    // Solve; drop guided corners the joint solve does not explain; again while any were dropped.
    FramePose pose;
    for (int it = 0; it < 4; ++it) {
      pose = solve_board_pose(board, views, obs, board_from_rig, options.pose);
      if (!solved(pose)) break;
      bool dropped = false;
      const double max2 = options.guided_max_residual_px * options.guided_max_residual_px;
      for (size_t k = first_guided; k < obs.size();) {
        ViewObservations& o = obs[k];
        const StaticView& view = views[static_cast<size_t>(o.view)];
        const Rigid3 cam_from_board = view.cam_from_world * pose.world_from_board;
        const size_t before = o.corners.size();
        std::erase_if(o.corners, [&](const CornerObservation& c) {
          const Vec3 p = cam_from_board * *board.corner_point(c.corner_id);
          const auto uv = p.z() > 0 ? view.camera.project(p) : std::nullopt;
          return !uv || (*uv - c.uv_px).squaredNorm() > max2;
        });
        dropped = dropped || o.corners.size() != before;
        if (static_cast<int>(o.corners.size()) < std::max(1, options.guided_min_corners)) {
          obs.erase(obs.begin() + static_cast<std::ptrdiff_t>(k));
          dropped = true;
        } else {
          ++k;
        }
      }
      if (!dropped) break;
    }
    if (!solved(pose) || (solved(best) && pose.num_views <= best.num_views)) break;
    std::vector<std::string> gv;
    for (size_t k = first_guided; k < obs.size(); ++k)
      if (contains(pose.views_used, name(obs[k].view))) gv.push_back(name(obs[k].view));
    if (gv.empty()) break;  // the guided views were all rejected: nothing gained
    best = pose;
    best_obs = std::move(obs);
    best_guided = std::move(gv);
    pred = best.world_from_board;  // round 2: predict again from the better pose
  }
  if (used_observations) *used_observations = std::move(best_obs);
  if (guided_views) *guided_views = std::move(best_guided);
  return best;
}

TrackedFrame RigTracker::track(int frame) {
  TrackedFrame out;
  if (frame == chunk_start(frame)) reset_prediction();  // a chunk starts from no earlier pose
  // The views decode on the detection threads (each reader on one thread),
  // into the buffers of the frame before.
  images_.resize(views_.size());
  std::vector<cv::Mat>& images = images_;
  {
    std::vector<storage::ImageStatus> status(views_.size(), storage::ImageStatus::kOk);
    std::vector<std::string> message(views_.size());
    for_each_view_parallel(views_.size(), options_.detection_threads, [&](size_t v) {
      try {  // nothing may escape a thread; a throwing backend reads as an unreadable frame
        readers_[v].read_into(frame, images[v], &status[v], &message[v]);
      } catch (const std::exception& e) {
        images[v].release();
        status[v] = storage::ImageStatus::kUnreadable;
        message[v] = fmt::format("{}: frame {}: {}", readers_[v].path_of(frame), frame, e.what());
      }
    });
    for (size_t v = 0; v < views_.size(); ++v) {
      out.image_status[views_[v].name] = status[v];
      if (status[v] != storage::ImageStatus::kOk) out.image_message[views_[v].name] = message[v];
    }
  }
  const auto detect_and_solve = [&](const std::vector<cv::Rect>* rois) {
    std::vector<ViewObservations> obs = detect_views(images, rois);
    for (size_t v = 0; v < views_.size(); ++v) out.corners_seen[views_[v].name] = static_cast<int>(obs[v].corners.size());
    std::erase_if(obs, [](const ViewObservations& o) { return o.corners.empty(); });
    out.pose = solve_board_pose(board_, views_, obs, board_from_rig_, options_.pose);
    out.observations = std::move(obs);
  };
  const bool guided = options_.guided_corners && board_type_info(board_.type()).saddle_corners;
  const auto add_guided = [&](const Rigid3& prediction, bool from_previous) {
    std::vector<ViewObservations> used;
    std::vector<std::string> gviews;
    FramePose p = solve_with_guided_corners(board_, views_, images, out.observations, out.pose, prediction,
                                            board_from_rig_, options_, &used, &gviews);
    if (gviews.empty()) return;                       // nothing gained
    if (from_previous && p.num_views < 2) return;  // an extrapolated prediction needs two views to agree
    out.pose = std::move(p);
    out.observations = std::move(used);
    out.guided_views = std::move(gviews);
    out.guided_from_previous = from_previous;
    for (const auto& o : out.observations)
      if (contains(out.guided_views, views_[static_cast<size_t>(o.view)].name))
        out.corners_seen[views_[static_cast<size_t>(o.view)].name] = static_cast<int>(o.corners.size());
  };
  const int age = frame - last_pose_frame_;
  // The poses before this frame say where the board is (ROI search, the single-view check below).
  const bool have_motion = last_pose_frame_ >= 0 && age >= 1 && age <= options_.roi_max_age_frames;
  const bool predict = options_.predict_roi && have_motion;
  // Every view's corners predicted from `prediction` and refined, no
  // detector (TrackOptions::track_saddle_corners): taken for the frame when
  // their solve uses at least `min_views` views.
  const auto track_corners = [&](const Rigid3 prediction, int min_views) {
    std::vector<ViewObservations> used;
    std::vector<std::string> gviews;
    FramePose p = solve_with_guided_corners(board_, views_, images, {}, FramePose{}, prediction, board_from_rig_,
                                            options_, &used, &gviews);
    if (!solved(p) || p.num_views < min_views) return false;
    out.pose = std::move(p);
    out.observations = std::move(used);
    out.guided_views = std::move(gviews);
    for (const auto& v : views_) out.corners_seen[v.name] = 0;
    for (const auto& o : out.observations)
      out.corners_seen[views_[static_cast<size_t>(o.view)].name] = static_cast<int>(o.corners.size());
    return true;
  };
  const bool track_saddles = guided && options_.track_saddle_corners;
  if (predict && track_saddles && track_corners(extrapolated_pose(frame), std::max(2, last_num_views_)))
    out.guided_from_previous = out.roi_search = true;  // tracked, not searched
  if (predict && !out.roi_search) {
    std::vector<cv::Rect> rois;
    for (const auto& v : views_)
      rois.push_back(predict_board_roi(board_, v, last_world_from_board_, options_.roi_margin_frac,
                                       options_.roi_margin_px));
    detect_and_solve(&rois);
    if (guided && !solved(out.pose)) add_guided(extrapolated_pose(frame), true);
    out.roi_search = solved(out.pose);
  }
  if (!out.roi_search) detect_and_solve(nullptr);  // no prediction, or lost: full images
  // One view of a planar board: IPPE's two poses fit its corners almost
  // equally, and on an oblique view the wrong one can win by cost (checkerboard
  // seed 2, a 300-frame walk: three frames 763 mm and 116° off, which put the
  // mocap's head 0.67 m from the rig). Where the motion says where the board
  // is and the other pose agrees with it (and fits the corners), that one is
  // taken. A single view that agrees with neither keeps its own pose, still
  // flagged single_view: the poses before it predict nothing in a take whose
  // board jumps between held poses (hand-eye), and no pose would lose a frame
  // that one view solved right.
  if (out.pose.status == storage::RigPoseStatus::kSingleView && have_motion) {
    const Rigid3 expected = extrapolated_pose(frame);
    if (board_pose_distance(board_, out.pose.world_from_board, expected) > 1) {
      FramePose twin = solve_board_pose(board_, views_, out.observations, board_from_rig_, options_.pose, &expected);
      if (solved(twin) && board_pose_distance(board_, twin.world_from_board, expected) <= 1) out.pose = std::move(twin);
    }
  }
  if (guided && solved(out.pose) && !out.guided_from_previous) add_guided(out.pose.world_from_board, false);
  // Every view's corners refined from the frame's own pose, the detected
  // ones too: one kind of corner in every frame, whichever way it was found
  // (a tracked frame's from its own pose, not the extrapolation). The
  // detector's corners in grazing views are 0.4–2 px off (see
  // guided_corners); mixing them with refined ones from frame to frame made
  // neighbouring poses disagree by more than either's error.
  if (track_saddles && solved(out.pose)) track_corners(out.pose.world_from_board, out.pose.num_views);
  // The prediction keeps the pose as the store gives it back, not the
  // solver's world_from_board: the store's reader builds world_from_rig anew
  // from the stored quaternion (the Rigid3 constructor normalises it again),
  // and a resumed job predicts from that; both runs then start from the same bits.
  if (solved(out.pose))
    remember_solved_pose(frame, Rigid3(out.pose.world_from_rig.rotation, out.pose.world_from_rig.translation),
                         out.pose.num_views);
  out.pose.frame = frame;
  return out;
}

void RigTracker::remember_solved_pose(int frame, const Rigid3& world_from_rig, int num_views) {
  last_num_views_ = num_views;
  if (last_pose_frame_ >= 0 && last_pose_frame_ < frame) {
    prev_world_from_board_ = last_world_from_board_;
    prev_pose_frame_ = last_pose_frame_;
  }
  last_world_from_board_ = world_from_rig * rig_from_board_;
  last_pose_frame_ = frame;
}

}  // namespace egocap::capture
