#include "capture/board_views.h"

#include <algorithm>

#include "capture/board.h"
#include "capture/board_type.h"
#include "capture/track.h"
#include "core/error.h"

namespace egocap::capture {

struct StaticBoardObserver::Impl {
  Board board;
  Rigid3 rig_from_board, board_from_rig;
  std::vector<StaticView> views;
  std::vector<FrameReader> readers;
  std::vector<BoardDetector> detectors;
  int min_corners = 4;
};

StaticBoardObserver::StaticBoardObserver(const Session& session, const std::string& sequence, DetectorOptions detector,
                                         int min_corners)
    : impl_(std::make_unique<Impl>(Impl{Board::load(session.board), {}, {}, {}, {}, {}, min_corners})) {
  const SessionSequence* seq = session.find_sequence(sequence);
  if (!seq) throw_input_error(session.root.string(), "no sequence '{}' in the session", sequence);
  for (const auto& [cam, src] : seq->static_views) {
    const SessionStaticCamera* c = session.find_static_camera(cam);
    if (!c)
      throw_input_error(session.root.string(), "sequence '{}': view '{}' has no calibration in /static_cameras",
                        sequence, cam);
    impl_->views.push_back(load_static_view(cam, require_calibration(session, *c)));
    impl_->readers.emplace_back(src);
    impl_->detectors.emplace_back(impl_->board, detector);
  }
  if (impl_->views.empty()) throw_input_error(session.root.string(), "sequence '{}' has no static views", sequence);
  impl_->board_from_rig = session_board_from_rig(session);
  impl_->rig_from_board = impl_->board_from_rig.inverse();
}

StaticBoardObserver StaticBoardObserver::for_stored_sequence(const storage::Store& store, storage::SequenceId sequence,
                                                             DetectorOptions detector) {
  const storage::SequenceRow seq = store.get_sequence(sequence);
  const storage::SessionRow ses = store.get_session(seq.session);
  const Session s = session_from_json(ses.manifest, ses.root_path, ses.root_path + "/session.json");
  return StaticBoardObserver(s, seq.name, detector);
}

StaticBoardObserver::~StaticBoardObserver() = default;
StaticBoardObserver::StaticBoardObserver(StaticBoardObserver&&) noexcept = default;

std::vector<StaticBoardCorners> StaticBoardObserver::observe(int frame, const std::optional<Rigid3>& world_from_rig,
                                                             int threads) {
  Impl& m = *impl_;
  std::vector<cv::Mat> images(m.views.size());
  for (size_t v = 0; v < m.views.size(); ++v) {
    storage::ImageStatus status{};
    images[v] = m.readers[v].read(frame, &status);
  }
  std::vector<cv::Rect> rois;
  if (world_from_rig)
    for (const auto& view : m.views)
      rois.push_back(predict_board_roi(m.board, view, *world_from_rig * m.rig_from_board, TrackOptions{}.roi_margin_frac,
                                       TrackOptions{}.roi_margin_px));
  std::vector<ViewObservations> obs;
  if (world_from_rig && board_type_info(m.board.type()).saddle_corners) {
    // A checkerboard's corners as track-rig takes them where it can: refined
    // from the pose's prediction (capture/track.h guided_view_corners). The
    // whole-board detector places grazing views' corners 0.4-2 px off (4 of
    // 300 clean frames of a seed 2 walk flagged at 1280x1024); the refinement
    // finds the saddles within min(0.3 squares, 3 px) of the prediction, so a
    // pose a few millimetres off still meets the true corners (and shows
    // it). A view whose corners it rejects is detected in the predicted
    // region only: findChessboardCornersSB over a whole image that does not
    // show the board costs ~100 ms a view (1 frame/s at 640x512), and a board
    // the pose puts nowhere near says nothing about the pose.
    obs.resize(m.views.size());
    std::vector<int> all(m.views.size());
    for (size_t v = 0; v < all.size(); ++v) {
      all[v] = static_cast<int>(v);
      obs[v].view = all[v];
    }
    const TrackOptions track;
    for (auto& g : guided_view_corners(m.board, m.views, images, *world_from_rig * m.rig_from_board, all, track.guided,
                                       std::max(m.min_corners, track.guided_min_corners)))
      obs[static_cast<size_t>(g.view)].corners = std::move(g.corners);
    std::vector<cv::Rect> missed(m.views.size());
    bool any = false;
    for (size_t v = 0; v < obs.size(); ++v)
      if (static_cast<int>(obs[v].corners.size()) < m.min_corners) {
        missed[v] = rois[v];
        any = any || !rois[v].empty();
      }
    if (any) {
      const auto detected = detect_parallel(m.detectors, images, threads, &missed);
      for (size_t v = 0; v < obs.size(); ++v)
        if (!missed[v].empty()) obs[v].corners = detected[v].corners;
    }
  } else {
    obs = detect_parallel(m.detectors, images, threads, world_from_rig ? &rois : nullptr);
    // Where the predicted region shows too little, the whole image.
    std::vector<cv::Mat> again(m.views.size());
    bool any = false;
    for (size_t v = 0; v < obs.size(); ++v)
      if (world_from_rig && static_cast<int>(obs[v].corners.size()) < m.min_corners && !images[v].empty()) {
        again[v] = images[v];
        any = true;
      }
    if (any) {
      const auto full = detect_parallel(m.detectors, again, threads);
      for (size_t v = 0; v < obs.size(); ++v)
        if (!again[v].empty()) obs[v].corners = full[v].corners;
    }
  }
  std::vector<StaticBoardCorners> out;
  for (size_t v = 0; v < obs.size(); ++v) {
    if (static_cast<int>(obs[v].corners.size()) < m.min_corners) continue;
    StaticBoardCorners c{m.views[v], {}, {}};
    for (const auto& corner : obs[v].corners)
      if (const auto p = m.board.corner_point(corner.corner_id)) {
        c.points_in_rig.push_back(m.rig_from_board * *p);
        c.uv_px.push_back(corner.uv_px);
      }
    out.push_back(std::move(c));
  }
  return out;
}

}  // namespace egocap::capture
