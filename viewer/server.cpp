#include "viewer/server.h"

#include <algorithm>
#include <atomic>
#include <charconv>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <fstream>
#include <future>
#include <list>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>
#include <unordered_map>

#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <httplib.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "core/camera.h"
#include "core/camera_io.h"
#include "core/error.h"
#include "core/frame_source.h"
#include "core/image_io.h"
#include "core/skeleton.h"
#include "viewer/image_cache.h"
#include "viewer/web_assets.h"

namespace egocap::viewer {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using storage::CameraId;
using storage::FrameId;
using storage::SampleId;
using storage::SequenceId;
using storage::SessionId;

/// The widths the page asks for; a request is rounded up to one of them (or the full width).
constexpr int kWidthBuckets[] = {160, 320, 640, 1280};
constexpr int kStaticViewWidth = 320;   ///< what the frame view asks for a static view
constexpr int kFisheyeViewWidth = 640;  ///< ... and for a fisheye view
constexpr int kJpegQuality = 90;

/// An answer a handler gives by throwing: status and a message for the user.
struct HttpError {
  int status;
  std::string message;
};
[[noreturn]] void not_found(std::string message) { throw HttpError{404, std::move(message)}; }

/// A store row id from a URL part: decimal digits only, positive, no overflow.
int64_t parse_id(const std::string& text, const char* what) {
  int64_t v = 0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, v);
  if (ec != std::errc() || ptr != end || v <= 0) not_found(fmt::format("no {} with id '{}'", what, text));
  return v;
}

json number_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

int width_bucket(int asked, int full_width) {
  if (asked <= 0) return full_width;
  for (const int w : kWidthBuckets)
    if (asked <= w) return std::min(w, full_width);
  return full_width;
}

std::string read_file_bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) not_found(fmt::format("cannot read '{}'", path.string()));
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

// What Viewer::Impl keeps of the store. Not in the anonymous namespace: a type
// of it may not be a member of Viewer::Impl, which has linkage, once this file
// is included by another (GCC's -Wsubobject-linkage; cmake/EgocapUnity.cmake).
struct FrameInfo {
  SessionId session;
  SequenceId sequence;
  int64_t index = 0;
  double timestamp_s = 0;
};

struct SequenceInfo {
  SessionId session;
  storage::SequenceRow row;
  std::vector<FrameId> frames;  ///< by index (frames missing from the store: id 0)
};

struct SessionInfo {
  storage::SessionRow row;
  std::vector<storage::Stored<CameraId, storage::CameraRow>> cameras;
  std::map<int64_t, CameraModel> models;  ///< camera id -> its model (cameras whose model parses)
  std::map<std::string, SequenceId> sequences;
  std::vector<storage::Stored<storage::SubjectId, storage::SubjectRow>> subjects;
};

// ---------------------------------------------------------------------------
std::vector<std::optional<Vec2>> project_board(const BoardGeometry& board, const CameraModel& camera,
                                               const Rigid3& cam_from_world, const Rigid3& world_from_rig) {
  const Rigid3 cam_from_rig = cam_from_world * world_from_rig;
  std::vector<std::optional<Vec2>> out;
  out.reserve(board.corners_in_rig_m.size());
  for (const Vec3& x_in_rig : board.corners_in_rig_m) out.push_back(project(camera, cam_from_rig * x_in_rig));
  return out;
}

std::vector<Vec2> valid_fov_outline(const CameraModel& camera, int samples) {
  const auto* ocam = std::get_if<OCamCamera>(&camera);
  if (!ocam || !(ocam->max_angle_rad > 0) || samples < 3) return {};
  // Just inside the bound: on it, project() may refuse the ray.
  const double angle_rad = ocam->max_angle_rad * (1 - 1e-6);
  std::vector<Vec2> out;
  for (int i = 0; i < samples; ++i) {
    const double phi = 2 * M_PI * i / samples;
    const Vec3 ray(std::sin(angle_rad) * std::cos(phi), std::sin(angle_rad) * std::sin(phi), std::cos(angle_rad));
    if (const auto uv = project(camera, ray)) out.push_back(*uv);
  }
  return out;
}

void ViewerOptions::validate(const std::string& where) const {
  if (db.empty()) throw_input_error(where, "--db: a label store is required");
  if (host.empty()) throw_input_error(where, "--host: empty");
  if (port < 0 || port > 65535) throw_input_error(where, "--port: expected 0..65535, got {}", port);
  if (threads < 1 || threads > 256) throw_input_error(where, "threads: expected 1..256, got {}", threads);
  if (cache_bytes < (size_t{1} << 20)) throw_input_error(where, "cache: expected at least 1 MiB, got {} bytes", cache_bytes);
}

// ---------------------------------------------------------------------------
struct Viewer::Impl {
  ViewerOptions options;
  mutable std::mutex store_mutex;  // guards `store` (one connection, one thread at a time)
  storage::Store store;
  std::map<int64_t, SessionInfo> sessions;                    // by session id
  std::map<std::string, SessionId> session_by_name;
  std::map<int64_t, SequenceInfo> sequences;                  // by sequence id
  std::unordered_map<int64_t, FrameInfo> frames;              // by frame id
  std::map<int64_t, std::optional<BoardGeometry>> boards;     // by session id (hook's answer)

  ImageCache images;
  static constexpr size_t kDecodedKept = 20;  // two frames' views (4-5 MB each at 1280x1024)
  std::mutex decoded_mutex;
  std::list<std::pair<fs::path, cv::Mat>> decoded_images;  // most recent first
  // As many as decodes are kept: the first two frames after start decode into
  // touched pages, and from then on every eviction hands one on.
  static constexpr size_t kSpareBuffers = kDecodedKept;
  std::vector<cv::Mat> spare_buffers;  // decode buffers for reuse (guarded by decoded_mutex)
  std::map<std::string, std::shared_future<cv::Mat>> decoding;  // file -> being decoded
  std::atomic<int64_t> decoded{0}, hits{0};
  std::mutex detections_mutex;
  std::map<std::pair<int64_t, int64_t>, std::string> detections;  // (frame, camera) -> JSON
  std::map<std::pair<int64_t, int64_t>, std::shared_future<std::string>> detecting;  // being computed
  std::mutex summaries_mutex;
  std::map<int64_t, std::string> summaries;                   // sequence id -> JSON

  httplib::Server server;
  std::thread server_thread;
  int bound_port = -1;
  int listen_socket = -1;  // the server's socket (owned by `server`), for its backlog

  // Prefetch of the next frame's images: one worker, a short queue.
  std::mutex prefetch_mutex;
  std::condition_variable prefetch_cv;
  std::deque<int64_t> prefetch_queue;  // frame ids
  std::set<int64_t> prefetched;
  bool stopping = false;
  std::thread prefetch_thread;

  explicit Impl(ViewerOptions o) : options(std::move(o)), store(open_store(options)), images(options.cache_bytes) {
    build_index();
    // Image URLs are store row ids, meaningful in one store only, and the
    // browser caches them: a tag of this store (path, size, time) and of this
    // start in every image URL keeps another store's images, served later on
    // the same port, out of that cache. The server ignores it.
    std::error_code ec;
    const auto mtime = fs::last_write_time(options.db, ec).time_since_epoch().count();
    store_tag = fmt::format("{:x}", std::hash<std::string>{}(fmt::format(
        "{}|{}|{}|{}", fs::absolute(options.db, ec).string(), fs::file_size(options.db, ec), mtime,
        std::chrono::steady_clock::now().time_since_epoch().count())));
  }
  std::string store_tag;

  static storage::Store open_store(const ViewerOptions& o) {
    storage::OpenOptions oo;
    oo.read_only = true;
    return storage::Store::open(o.db, oo);
  }

  void build_index() {
    for (auto& [sid, srow] : store.sessions()) {
      SessionInfo info;
      info.row = srow;
      info.cameras = store.cameras(sid);
      for (const auto& c : info.cameras) {
        try {
          info.models.emplace(c.id.value, camera_model_from_json(c.row.model, fmt::format("camera '{}'", c.row.name)));
        } catch (const std::exception& e) {
          spdlog::warn("view: {}: camera '{}': its model does not parse ({}); no overlays in its view",
                       options.db.string(), c.row.name, e.what());
        }
      }
      info.subjects = store.subjects(sid);
      for (auto& [qid, qrow] : store.sequences(sid)) {
        info.sequences.emplace(qrow.name, qid);
        SequenceInfo seq;
        seq.session = sid;
        seq.row = qrow;
        for (const auto& f : store.frames(qid)) {
          if (f.row.index < 0 || f.row.index > 10'000'000) continue;
          if (static_cast<size_t>(f.row.index) >= seq.frames.size()) seq.frames.resize(f.row.index + 1);
          seq.frames[f.row.index] = f.id;
          frames.emplace(f.id.value, FrameInfo{sid, qid, f.row.index, f.row.timestamp_s});
        }
        sequences.emplace(qid.value, std::move(seq));
      }
      session_by_name.emplace(srow.name, sid);
      sessions.emplace(sid.value, std::move(info));
    }
  }

  // --- lookups that answer 404 -------------------------------------------------
  const SessionInfo& session_named(const std::string& name) const {
    const auto it = session_by_name.find(name);
    if (it == session_by_name.end()) not_found(fmt::format("no session named '{}' in {}", name, options.db.string()));
    return sessions.at(it->second.value);
  }
  const SequenceInfo& sequence_named(const std::string& session, const std::string& name) const {
    const SessionInfo& s = session_named(session);
    const auto it = s.sequences.find(name);
    if (it == s.sequences.end()) not_found(fmt::format("session '{}' has no sequence named '{}'", session, name));
    return sequences.at(it->second.value);
  }
  FrameId frame_at(const SequenceInfo& q, const std::string& index_text) const {
    int64_t index = -1;
    const char* end = index_text.data() + index_text.size();
    const auto [ptr, ec] = std::from_chars(index_text.data(), end, index);
    if (ec != std::errc() || ptr != end || index < 0 || static_cast<size_t>(index) >= q.frames.size() ||
        q.frames[index].value == 0)
      not_found(fmt::format("sequence '{}' has no frame {} (it has {} frames in the store)", q.row.name, index_text,
                            q.frames.size()));
    return q.frames[index];
  }
  const FrameInfo& frame_with_id(int64_t id) const {
    const auto it = frames.find(id);
    if (it == frames.end()) not_found(fmt::format("no frame with id {}", id));
    return it->second;
  }
  const storage::Stored<CameraId, storage::CameraRow>& camera_with_id(const SessionInfo& s, int64_t id) const {
    for (const auto& c : s.cameras)
      if (c.id.value == id) return c;
    not_found(fmt::format("session '{}' has no camera with id {}", s.row.name, id));
  }

  const std::optional<BoardGeometry>& board_of(SessionId id) {
    std::lock_guard lock(store_mutex);  // the hook runs once per session
    auto it = boards.find(id.value);
    if (it == boards.end()) {
      std::optional<BoardGeometry> g;
      if (options.hooks.board) {
        try {
          g = options.hooks.board(sessions.at(id.value).row);
        } catch (const std::exception& e) {
          spdlog::warn("view: session '{}': no board overlay: {}", sessions.at(id.value).row.name, e.what());
        }
      }
      it = boards.emplace(id.value, std::move(g)).first;
    }
    return it->second;
  }

  // --- images --------------------------------------------------------------------
  /// The file of camera `camera`'s image at `frame`, from the store only.
  fs::path frame_image_file(const FrameInfo& f, FrameId frame, const storage::CameraRow& camera, CameraId camera_id) {
    std::vector<storage::FrameImageRow> rows;
    {
      std::lock_guard lock(store_mutex);
      rows = store.frame_images(frame);
    }
    for (const auto& r : rows) {
      if (r.camera != camera_id) continue;
      if (r.status != storage::ImageStatus::kOk)
        not_found(fmt::format("the image of camera '{}' at frame {} is {} in the store", camera.name, f.index,
                              storage::to_string(r.status)));
      if (r.image_path.empty())
        not_found(fmt::format("the image of camera '{}' at frame {} has no path in the store", camera.name, f.index));
      const fs::path p(r.image_path);  // a still, or "<video>#<frame>" (core/frame_source.h)
      return p.is_absolute() ? p : fs::path(sessions.at(f.session.value).row.root_path) / p;
    }
    not_found(fmt::format("camera '{}' has no image at frame {}", camera.name, f.index));
  }

  /// The decoded image (shared, not to be modified): the last kDecodedKept
  /// decodes are kept, so that the detections of a view just shown do not
  /// decode its file again.
  /// A buffer of an image decoded earlier and no longer kept, or an empty one.
  cv::Mat spare_buffer() {
    std::lock_guard lock(decoded_mutex);
    if (spare_buffers.empty()) return {};
    cv::Mat m = std::move(spare_buffers.back());
    spare_buffers.pop_back();
    return m;
  }

  cv::Mat decode(const fs::path& file) {
    std::promise<cv::Mat> promise;
    {
      std::unique_lock lock(decoded_mutex);
      for (auto it = decoded_images.begin(); it != decoded_images.end(); ++it)
        if (it->first == file) {
          decoded_images.splice(decoded_images.begin(), decoded_images, it);
          return it->second;
        }
      // Being decoded by another thread (the prefetch, or the page's other request): wait for it.
      if (const auto it = decoding.find(file.string()); it != decoding.end()) {
        std::shared_future<cv::Mat> pending = it->second;
        lock.unlock();
        return pending.get();
      }
      decoding.emplace(file.string(), promise.get_future().share());
    }
    cv::Mat image = spare_buffer();
    try {
      try {
        read_frame_into(file, image);
      } catch (const std::exception& e) {
        throw HttpError{404, e.what()};
      }
    } catch (...) {
      std::lock_guard lock(decoded_mutex);
      decoding.erase(file.string());
      promise.set_exception(std::current_exception());
      throw;
    }
    ++decoded;
    std::lock_guard lock(decoded_mutex);
    decoded_images.emplace_front(file, image);
    while (decoded_images.size() > kDecodedKept) {
      // Held by nobody else: its buffer decodes a later file (read_image_into).
      cv::Mat& old = decoded_images.back().second;
      if (old.u && old.u->refcount == 1 && spare_buffers.size() < kSpareBuffers) spare_buffers.push_back(std::move(old));
      decoded_images.pop_back();
    }
    decoding.erase(file.string());
    promise.set_value(image);
    return image;
  }

  /// Decodes, scales to the width bucket of `asked_width`, encodes as JPEG; cached.
  ImageCache::Bytes scaled_image(const fs::path& file, int asked_width) {
    const std::string key_all = fmt::format("{}|{}", file.string(), asked_width);
    if (auto hit = images.get(key_all)) {
      ++hits;
      return hit;
    }
    cv::Mat image = decode(file);
    if (image.depth() == CV_16U) image.convertTo(image, CV_8U, 1.0 / 257);
    if (image.channels() == 4) cv::cvtColor(image, image, cv::COLOR_BGRA2BGR);
    const int w = width_bucket(asked_width, image.cols);
    if (w < image.cols) {
      const int h = std::max(1, static_cast<int>(std::lround(static_cast<double>(image.rows) * w / image.cols)));
      cv::Mat scaled;
      cv::resize(image, scaled, cv::Size(w, h), 0, 0, cv::INTER_AREA);
      image = scaled;
    }
    std::vector<uchar> buf;
    if (!cv::imencode(".jpg", image, buf, {cv::IMWRITE_JPEG_QUALITY, kJpegQuality}))
      throw HttpError{500, fmt::format("{}: cannot encode as JPEG", file.string())};
    auto bytes = std::make_shared<const std::string>(buf.begin(), buf.end());
    images.put(key_all, bytes);
    return bytes;
  }

  // --- JSON ----------------------------------------------------------------------
  /// One entry per frame (rig status, fit RMS, labels, samples, QC flags), and the counts; cached.
  std::string sequence_summary(SequenceId qid) {
    {
      std::lock_guard lock(summaries_mutex);
      if (const auto it = summaries.find(qid.value); it != summaries.end()) return it->second;
    }
    const SequenceInfo& q = sequences.at(qid.value);
    const SessionInfo& s = sessions.at(q.session.value);
    json frames_json = json::array();
    std::map<std::string, int64_t> rig_counts = {{"ok", 0}, {"single_view", 0}, {"interpolated", 0}, {"missing", 0},
                                                 {"none", 0}};
    int64_t labelled_frames = 0, samples_total = 0, qc_total = 0, qc_flagged = 0;
    {
      std::lock_guard lock(store_mutex);
      std::map<int64_t, storage::RigPoseRow> rig;
      for (auto& r : store.rig_poses(qid)) rig.emplace(r.frame.value, r);
      std::map<int64_t, int> labels;  // frame id -> labelled (visibility > 0) original labels
      storage::Label2dQuery lq;
      lq.session = s.row.name;
      lq.sequence = q.row.name;
      lq.include_mirrored = false;
      storage::Label2dReader reader = store.read_labels_2d(lq);
      storage::Label2dRecord rec;
      while (reader.next(rec))
        if (rec.visibility != Visibility::kNotLabelled) ++labels[rec.frame.value];
      std::map<int64_t, std::pair<int, int>> qc;  // frame id -> (results, flagged)
      for (const auto& r : store.qc_results(qid)) {
        auto& [n, flagged] = qc[r.frame.value];
        ++n;
        flagged += r.flagged ? 1 : 0;
      }
      for (size_t i = 0; i < q.frames.size(); ++i) {
        const FrameId fid = q.frames[i];
        if (fid.value == 0) continue;
        json f = {{"index", i}};
        if (const auto it = rig.find(fid.value); it != rig.end()) {
          const std::string status = storage::to_string(it->second.status);
          f["rig"] = status;
          f["rms_px"] = number_or_null(it->second.rms_px);
          f["num_views"] = it->second.num_views;
          ++rig_counts[status];
        } else {
          f["rig"] = nullptr;
          ++rig_counts["none"];
        }
        const int n_labels = labels.count(fid.value) ? labels[fid.value] : 0;
        f["labels"] = n_labels;
        labelled_frames += n_labels > 0 ? 1 : 0;
        int64_t n_samples = 0;
        for (const auto& c : s.cameras)
          if (c.row.kind == storage::CameraKind::kFisheye) n_samples += store.samples(fid, c.id).size();
        f["samples"] = n_samples;
        samples_total += n_samples;
        const auto qit = qc.find(fid.value);
        f["qc"] = qit == qc.end() ? 0 : qit->second.first;
        f["qc_flagged"] = qit == qc.end() ? 0 : qit->second.second;
        if (qit != qc.end()) {
          qc_total += qit->second.first;
          qc_flagged += qit->second.second;
        }
        frames_json.push_back(std::move(f));
      }
    }
    json j = {{"session", s.row.name},
              {"sequence", q.row.name},
              {"kind", storage::to_string(q.row.kind)},
              {"frame_rate_hz", q.row.frame_rate_hz},
              {"num_frames", q.row.num_frames},
              {"frames_in_store", frames_json.size()},
              {"rig", rig_counts},
              {"labelled_frames", labelled_frames},
              {"samples", samples_total},
              {"qc", {{"results", qc_total}, {"flagged", qc_flagged}}},
              {"frames", std::move(frames_json)}};
    std::string text = j.dump();
    std::lock_guard lock(summaries_mutex);
    summaries.emplace(qid.value, text);
    return text;
  }

  json sessions_json() {
    json out = json::array();
    for (const auto& [sid, s] : sessions) {
      int n_static = 0, n_fisheye = 0;
      for (const auto& c : s.cameras) (c.row.kind == storage::CameraKind::kStatic ? n_static : n_fisheye)++;
      json seqs = json::array();
      for (const auto& [name, qid] : s.sequences) {
        json q = json::parse(sequence_summary(qid));
        q.erase("frames");
        seqs.push_back(std::move(q));
      }
      json subjects = json::array();
      for (const auto& sub : s.subjects) subjects.push_back({{"name", sub.row.name}, {"split", storage::to_string(sub.row.split)}});
      out.push_back({{"name", s.row.name},
                     {"root", s.row.root_path},
                     {"subjects", subjects},
                     {"static_cameras", n_static},
                     {"fisheye_cameras", n_fisheye},
                     {"sequences", std::move(seqs)}});
    }
    return out;
  }

  static json points_json(const std::vector<Vec2>& pts) {
    json a = json::array();
    for (const Vec2& p : pts) a.push_back({p.x(), p.y()});
    return a;
  }

  json sample_json(const storage::Stored<SampleId, storage::SampleRow>& s) const {
    json labels = json::array();
    for (const auto& l : s.row.labels)
      labels.push_back({{"label", static_cast<int>(l.label)},
                        {"u", number_or_null(l.uv_px.x())},
                        {"v", number_or_null(l.uv_px.y())},
                        {"visibility", static_cast<int>(l.visibility)}});
    return {{"id", s.id.value},
            {"image", fmt::format("/api/sample/{}/image?s={}", s.id.value, store_tag)},
            {"width", s.row.width_px},
            {"height", s.row.height_px},
            {"job_seed", s.row.job_seed},
            {"sample_index", s.row.sample_index},
            {"file", s.row.image_path},
            {"params", s.row.params},
            {"labels", std::move(labels)}};
  }

  json frame_json(const SequenceInfo& q, FrameId fid) {
    const FrameInfo& f = frames.at(fid.value);
    const SessionInfo& s = sessions.at(q.session.value);
    const std::optional<BoardGeometry>& board = board_of(q.session);
    std::optional<storage::RigPoseRow> rig;
    std::vector<storage::FrameImageRow> image_rows;
    std::vector<storage::QcResultRow> qc_rows;
    std::map<int64_t, std::vector<storage::Label2dRow>> labels;  // camera id -> its own labels
    std::map<int64_t, std::vector<storage::Stored<SampleId, storage::SampleRow>>> samples;
    {
      std::lock_guard lock(store_mutex);
      rig = store.rig_pose(fid);
      image_rows = store.frame_images(fid);
      for (const auto& c : s.cameras) {
        if (c.row.kind != storage::CameraKind::kFisheye) continue;
        labels[c.id.value] = store.labels_2d(fid, c.id);
        samples[c.id.value] = store.samples(fid, c.id);
      }
      for (auto& r : store.qc_results(f.sequence))
        if (r.frame == fid) qc_rows.push_back(std::move(r));
    }
    auto image_row = [&](CameraId id) -> const storage::FrameImageRow* {
      for (const auto& r : image_rows)
        if (r.camera == id) return &r;
      return nullptr;
    };
    json static_views = json::array(), fisheye_views = json::array();
    for (const auto& c : s.cameras) {
      const auto* model = s.models.count(c.id.value) ? &s.models.at(c.id.value) : nullptr;
      const storage::FrameImageRow* img = image_row(c.id);
      const bool is_static = c.row.kind == storage::CameraKind::kStatic;
      json v = {{"camera", c.row.name}, {"camera_id", c.id.value}};
      int width = 0, height = 0;
      if (model) std::visit([&](const auto& m) { width = m.width, height = m.height; }, *model);
      v["width"] = width;
      v["height"] = height;
      v["status"] = img ? storage::to_string(img->status) : "none";
      v["image"] = img && img->status == storage::ImageStatus::kOk
                       ? json(fmt::format("/api/image/{}/{}?w={}&s={}", fid.value, c.id.value,
                                          is_static ? kStaticViewWidth : kFisheyeViewWidth, store_tag))
                       : json(nullptr);
      if (is_static) {
        json reprojected = json::array();
        if (board && model && c.row.cam_from_world && rig && rig->world_from_rig) {
          for (const auto& p : project_board(*board, *model, *c.row.cam_from_world, *rig->world_from_rig))
            reprojected.push_back(p ? json({p->x(), p->y()}) : json(nullptr));
        }
        v["board"] = std::move(reprojected);
        v["detections"] = options.hooks.detect_board && img && img->status == storage::ImageStatus::kOk
                              ? json(fmt::format("/api/detections/{}/{}", fid.value, c.id.value))
                              : json(nullptr);
        static_views.push_back(std::move(v));
      } else {
        json ls = json::array();
        for (const auto& l : labels[c.id.value]) {
          if (l.mirrored_from) continue;  // mirrored labels lie in the other camera's flipped image
          ls.push_back({{"label", static_cast<int>(l.label)},
                        {"name", std::string(label_name(l.label))},
                        {"u", number_or_null(l.uv_px.x())},
                        {"v", number_or_null(l.uv_px.y())},
                        {"visibility", static_cast<int>(l.visibility)},
                        {"flags", l.flags}});
        }
        v["labels"] = std::move(ls);
        v["image_circle"] = nullptr;
        v["fov_outline"] = json::array();
        if (model) {
          if (const auto* ocam = std::get_if<OCamCamera>(model); ocam && ocam->image_circle)
            v["image_circle"] = {{"u", ocam->image_circle->centre_px.x()},
                                 {"v", ocam->image_circle->centre_px.y()},
                                 {"r", ocam->image_circle->radius_px}};
          v["fov_outline"] = points_json(valid_fov_outline(*model));
        }
        json ss = json::array();
        for (const auto& smp : samples[c.id.value]) ss.push_back(sample_json(smp));
        v["samples"] = std::move(ss);
        fisheye_views.push_back(std::move(v));
      }
    }
    json edges = json::array();
    if (board)
      for (const auto& e : board->edges) edges.push_back({e[0], e[1]});
    json bones = json::array();
    for (const auto& [a, b] : kLabelBones) bones.push_back({a, b});
    json label_names = json::array();
    for (const auto n : kLabelNames) label_names.push_back(std::string(n));
    json qc = json::array();
    for (const auto& r : qc_rows) {
      std::string cam;
      if (r.camera)
        for (const auto& c : s.cameras)
          if (c.id == *r.camera) cam = c.row.name;
      qc.push_back({{"check", r.check_name}, {"camera", cam}, {"value", number_or_null(r.value)},
                    {"flagged", r.flagged}, {"message", r.message}});
    }
    json rig_json = nullptr;
    if (rig)
      rig_json = {{"status", storage::to_string(rig->status)}, {"num_views", rig->num_views},
                  {"num_corners", rig->num_corners}, {"rms_px", number_or_null(rig->rms_px)},
                  {"sigma_rotation_rad", number_or_null(rig->sigma_rotation_rad)},
                  {"sigma_translation_m", number_or_null(rig->sigma_translation_m)}};
    return {{"session", s.row.name},
            {"sequence", q.row.name},
            {"index", f.index},
            {"frame_id", fid.value},
            {"timestamp_s", f.timestamp_s},
            {"frames_in_store", q.frames.size()},
            {"rig_pose", rig_json},
            {"static_views", std::move(static_views)},
            {"fisheye_views", std::move(fisheye_views)},
            {"board_edges", std::move(edges)},
            {"bones", std::move(bones)},
            {"label_names", std::move(label_names)},
            {"qc", std::move(qc)},
            {"features", {{"board", board.has_value()}, {"detections", static_cast<bool>(options.hooks.detect_board)},
                          {"rerender", static_cast<bool>(options.hooks.rerender)}}}};
  }

  /// The detections of one view, computed once: a second request (the page's,
  /// while the prefetch is at it) waits for the first one's result.
  std::string detections_json(int64_t frame_id, int64_t camera_id) {
    const std::pair key{frame_id, camera_id};
    std::promise<std::string> promise;
    {
      std::unique_lock lock(detections_mutex);
      if (const auto it = detections.find(key); it != detections.end()) return it->second;
      if (const auto it = detecting.find(key); it != detecting.end()) {
        std::shared_future<std::string> pending = it->second;
        lock.unlock();
        return pending.get();  // its HttpError, if it failed
      }
      detecting.emplace(key, promise.get_future().share());
    }
    try {
      std::string text = compute_detections(frame_id, camera_id);
      std::lock_guard lock(detections_mutex);
      if (detections.size() > 4096) detections.clear();
      detections.emplace(key, text);
      detecting.erase(key);
      promise.set_value(text);
      return text;
    } catch (...) {
      std::lock_guard lock(detections_mutex);
      detecting.erase(key);
      promise.set_exception(std::current_exception());
      throw;
    }
  }

  std::string compute_detections(int64_t frame_id, int64_t camera_id) {
    if (!options.hooks.detect_board) not_found("board detection is not available in this viewer");
    const FrameInfo& f = frame_with_id(frame_id);
    const SessionInfo& s = sessions.at(f.session.value);
    const auto& cam = camera_with_id(s, camera_id);
    if (cam.row.kind != storage::CameraKind::kStatic)
      not_found(fmt::format("camera '{}' is not a static camera", cam.row.name));
    const fs::path file = frame_image_file(f, FrameId{frame_id}, cam.row, cam.id);
    const cv::Mat image = decode(file);
    // Where the solved pose puts the board: the search region tracking uses.
    std::optional<cv::Rect> roi;
    {
      const std::optional<BoardGeometry>& board = board_of(f.session);
      std::optional<storage::RigPoseRow> rig;
      {
        std::lock_guard lock(store_mutex);
        rig = store.rig_pose(FrameId{frame_id});
      }
      const auto model = s.models.find(cam.id.value);
      if (board && rig && rig->world_from_rig && cam.row.cam_from_world && model != s.models.end()) {
        double u0 = INFINITY, v0 = INFINITY, u1 = -INFINITY, v1 = -INFINITY;
        for (const auto& p : project_board(*board, model->second, *cam.row.cam_from_world, *rig->world_from_rig)) {
          if (!p) continue;
          u0 = std::min(u0, p->x()), v0 = std::min(v0, p->y()), u1 = std::max(u1, p->x()), v1 = std::max(v1, p->y());
        }
        if (u0 <= u1) {
          const double mu = 0.5 * (u1 - u0) + 24, mv = 0.5 * (v1 - v0) + 24;
          const cv::Rect box(cv::Point(static_cast<int>(std::floor(std::max(-1e6, u0 - mu))), static_cast<int>(std::floor(std::max(-1e6, v0 - mv)))),
                             cv::Point(static_cast<int>(std::ceil(std::min(1e6, u1 + mu))), static_cast<int>(std::ceil(std::min(1e6, v1 + mv)))));
          roi = box & cv::Rect(0, 0, image.cols, image.rows);
        }
      }
    }
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<Vec2> corners;
    try {
      corners = options.hooks.detect_board(s.row, cam.row.name, image, roi);
    } catch (const std::exception& e) {
      throw HttpError{500, fmt::format("board detection in '{}' failed: {}", file.string(), e.what())};
    }
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return json{{"camera", cam.row.name}, {"corners", points_json(corners)}, {"detect_ms", ms}}.dump();
  }

  // --- samples -------------------------------------------------------------------
  std::pair<storage::SampleRow, fs::path> sample_file(int64_t id) {
    std::lock_guard lock(store_mutex);
    storage::SampleRow row;
    try {
      row = store.get_sample(SampleId{id});
    } catch (const InputError&) {
      not_found(fmt::format("no sample with id {}", id));
    }
    fs::path dir;
    if (row.job) {
      const storage::JobRow job = store.get_job(*row.job);
      if (job.params.is_object() && job.params.contains("out_dir") && job.params["out_dir"].is_string())
        dir = job.params["out_dir"].get<std::string>();
    }
    const fs::path file = dir.empty() ? fs::path(row.image_path) : dir / row.image_path;
    return {std::move(row), file};
  }

  std::string rerender_json(int64_t id) {
    if (!options.hooks.rerender) not_found("re-rendering is not available in this viewer");
    auto [row, file] = sample_file(id);
    const std::string stored = read_file_bytes(file);
    const auto t0 = std::chrono::steady_clock::now();
    std::string again;
    try {
      again = options.hooks.rerender(SampleId{id}, file.extension().string());
    } catch (const std::exception& e) {
      throw HttpError{500, fmt::format("re-rendering sample {} failed: {}", id, e.what())};
    }
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    const auto mismatch = std::mismatch(stored.begin(), stored.end(), again.begin(), again.end());
    const bool identical = stored == again;
    return json{{"sample", id},
                {"identical", identical},
                {"stored_bytes", stored.size()},
                {"rerendered_bytes", again.size()},
                {"first_difference", identical ? json(nullptr) : json(mismatch.first - stored.begin())},
                {"file", file.string()},
                {"rerender_ms", ms}}
        .dump();
  }

  // --- prefetch ------------------------------------------------------------------
  void queue_prefetch(const SequenceInfo& q, int64_t index) {
    const int64_t next = index + 1;
    if (next < 0 || static_cast<size_t>(next) >= q.frames.size() || q.frames[next].value == 0) return;
    queue_prefetch_frame(q.frames[next].value);
  }
  void queue_prefetch_frame(int64_t frame_id) {
    if (!options.prefetch_next_frame) return;
    std::lock_guard lock(prefetch_mutex);
    if (!prefetched.insert(frame_id).second) return;
    if (prefetched.size() > 100000) prefetched.clear();
    prefetch_queue.push_back(frame_id);
    while (prefetch_queue.size() > 4) prefetch_queue.pop_front();
    prefetch_cv.notify_one();
  }

  /// Decode buffers of the largest camera image (BGR), their pages touched
  /// here, before the server answers (~0.2 s of start-up): a fresh process's
  /// first decodes would otherwise pay every page fault (read_image_into).
  void prepare_spare_buffers() {
    int w = 0, h = 0;
    for (const auto& [id, s] : sessions)
      for (const auto& [cam, model] : s.models)
        if (image_width(model) * image_height(model) > w * h) w = image_width(model), h = image_height(model);
    if (w <= 0 || h <= 0 || static_cast<int64_t>(w) * h > (int64_t{1} << 26)) return;
    for (size_t k = 0; k < kSpareBuffers; ++k) {
      cv::Mat m(h, w, CV_8UC3, cv::Scalar::all(0));
      std::lock_guard lock(decoded_mutex);
      if (spare_buffers.size() >= kSpareBuffers) return;
      spare_buffers.push_back(std::move(m));
    }
  }

  void prefetch_loop() {
    // Background work at the lowest priority (Linux: per thread): it takes
    // the CPU that the page's own requests leave idle, never theirs.
    setpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()), 19);
    for (;;) {
      int64_t frame_id = 0;
      {
        std::unique_lock lock(prefetch_mutex);
        prefetch_cv.wait(lock, [&] { return stopping || !prefetch_queue.empty(); });
        if (stopping) return;
        frame_id = prefetch_queue.front();
        prefetch_queue.pop_front();
      }
      try {
        const FrameInfo& f = frames.at(frame_id);
        const SessionInfo& s = sessions.at(f.session.value);
        for (const auto& c : s.cameras) {
          {
            std::lock_guard lock(prefetch_mutex);
            if (stopping) return;
          }
          try {
            const fs::path file = frame_image_file(f, FrameId{frame_id}, c.row, c.id);
            scaled_image(file, c.row.kind == storage::CameraKind::kStatic ? kStaticViewWidth : kFisheyeViewWidth);
          } catch (const HttpError&) {
            // a missing image: the view says so when it is asked for
          }
        }
        // Then the board detections (the slower part), once the images are ready.
        for (const auto& c : s.cameras) {
          if (c.row.kind != storage::CameraKind::kStatic || !options.hooks.detect_board) continue;
          {
            std::lock_guard lock(prefetch_mutex);
            if (stopping) return;
          }
          try {
            detections_json(frame_id, c.id.value);
          } catch (const HttpError&) {
          }
        }
      } catch (const std::exception& e) {
        spdlog::debug("view: prefetch of frame id {}: {}", frame_id, e.what());
      }
    }
  }

  // --- routes --------------------------------------------------------------------
  /// Runs a handler; HttpError and any exception become a plain-text answer.
  template <typename F>
  static void guarded(httplib::Response& res, F&& body) {
    try {
      body();
    } catch (const HttpError& e) {
      res.status = e.status;
      res.set_content(e.message + "\n", "text/plain; charset=utf-8");
    } catch (const std::exception& e) {
      res.status = 500;
      res.set_content(std::string("error: ") + e.what() + "\n", "text/plain; charset=utf-8");
    }
  }

  static void send_json(httplib::Response& res, const std::string& text) {
    res.set_header("Cache-Control", "no-store");
    res.set_content(text, "application/json");
  }

  static void send_page(httplib::Response& res) {
    const WebAsset* page = find_web_asset("index.html");
    res.set_header("Cache-Control", "no-store");
    res.set_content(std::string(page->bytes), std::string(page->content_type));
  }

  void add_routes() {
    using httplib::Request;
    using httplib::Response;
    server.Get("/", [](const Request&, Response& res) { send_page(res); });
    server.Get(R"(/session/([^/]+))", [this](const Request& req, Response& res) {
      guarded(res, [&] {
        session_named(req.matches[1]);
        send_page(res);
      });
    });
    server.Get(R"(/session/([^/]+)/sequence/([^/]+))", [this](const Request& req, Response& res) {
      guarded(res, [&] {
        sequence_named(req.matches[1], req.matches[2]);
        send_page(res);
      });
    });
    server.Get(R"(/session/([^/]+)/sequence/([^/]+)/frame/([^/]+))", [this](const Request& req, Response& res) {
      guarded(res, [&] {
        frame_at(sequence_named(req.matches[1], req.matches[2]), req.matches[3]);
        send_page(res);
      });
    });
    server.Get(R"(/static/([^/]+))", [](const Request& req, Response& res) {
      guarded(res, [&] {
        const WebAsset* a = find_web_asset(std::string(req.matches[1]));
        if (!a || std::string_view(a->name) == "index.html") not_found(fmt::format("no file '{}'", req.path));
        res.set_header("Cache-Control", "no-cache");
        res.set_content(std::string(a->bytes), std::string(a->content_type));
      });
    });
    server.Get("/api/sessions", [this](const Request&, Response& res) {
      guarded(res, [&] { send_json(res, sessions_json().dump()); });
    });
    server.Get(R"(/api/session/([^/]+)/sequence/([^/]+))", [this](const Request& req, Response& res) {
      guarded(res, [&] {
        const SequenceInfo& q = sequence_named(req.matches[1], req.matches[2]);
        send_json(res, sequence_summary(sessions.at(q.session.value).sequences.at(q.row.name)));
      });
    });
    server.Get(R"(/api/session/([^/]+)/sequence/([^/]+)/frame/([^/]+))", [this](const Request& req, Response& res) {
      guarded(res, [&] {
        const SequenceInfo& q = sequence_named(req.matches[1], req.matches[2]);
        const FrameId fid = frame_at(q, req.matches[3]);
        send_json(res, frame_json(q, fid).dump());
        queue_prefetch(q, frames.at(fid.value).index);
      });
    });
    server.Get(R"(/api/image/([^/]+)/([^/]+))", [this](const Request& req, Response& res) {
      guarded(res, [&] {
        const int64_t frame_id = parse_id(req.matches[1], "frame");
        const int64_t camera_id = parse_id(req.matches[2], "camera");
        const FrameInfo& f = frame_with_id(frame_id);
        const auto& cam = camera_with_id(sessions.at(f.session.value), camera_id);
        const fs::path file = frame_image_file(f, FrameId{frame_id}, cam.row, cam.id);
        const auto bytes = scaled_image(file, width_param(req));
        res.set_header("Cache-Control", "max-age=3600");
        res.set_content(*bytes, "image/jpeg");
      });
    });
    server.Get(R"(/api/detections/([^/]+)/([^/]+))", [this](const Request& req, Response& res) {
      guarded(res, [&] {
        send_json(res, detections_json(parse_id(req.matches[1], "frame"), parse_id(req.matches[2], "camera")));
      });
    });
    server.Get(R"(/api/sample/([^/]+)/image)", [this](const Request& req, Response& res) {
      guarded(res, [&] {
        const auto [row, file] = sample_file(parse_id(req.matches[1], "sample"));
        const auto bytes = scaled_image(file, width_param(req));
        res.set_header("Cache-Control", "max-age=3600");
        res.set_content(*bytes, "image/jpeg");
      });
    });
    server.Post(R"(/api/sample/([^/]+)/rerender)", [this](const Request& req, Response& res) {
      guarded(res, [&] { send_json(res, rerender_json(parse_id(req.matches[1], "sample"))); });
    });
    server.set_error_handler([](const Request& req, Response& res) {
      if (res.body.empty()) {
        res.set_content(res.status == 404 ? fmt::format("not found: {}\n", req.path)
                                          : fmt::format("error {}: {}\n", res.status, req.path),
                        "text/plain; charset=utf-8");
      }
    });
    server.set_exception_handler([](const Request&, Response& res, std::exception_ptr ep) {
      res.status = 500;
      try {
        std::rethrow_exception(ep);
      } catch (const std::exception& e) {
        res.set_content(std::string("error: ") + e.what() + "\n", "text/plain; charset=utf-8");
      } catch (...) {
        res.set_content("error\n", "text/plain; charset=utf-8");
      }
    });
  }

  static int width_param(const httplib::Request& req) {
    if (!req.has_param("w")) return 0;
    const std::string w = req.get_param_value("w");
    int v = 0;
    const auto [ptr, ec] = std::from_chars(w.data(), w.data() + w.size(), v);
    if (ec != std::errc() || ptr != w.data() + w.size() || v < 0) throw HttpError{404, fmt::format("bad width '{}'", w)};
    return v;
  }
};

// ---------------------------------------------------------------------------
Viewer::Viewer(ViewerOptions options) {
  options.validate("egocap view");
  impl_ = std::make_unique<Impl>(std::move(options));
  const int threads = impl_->options.threads;
  impl_->server.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  impl_->server.set_keep_alive_timeout(2);
  impl_->server.set_payload_max_length(1 << 16);  // the viewer takes no uploads
  // cpp-httplib 0.11 listens with a backlog of 5 (compiled into Debian's
  // library): 50 clients connecting at once would see dropped SYNs and 1 s
  // retransmits. Keep the socket to raise the backlog after the bind (a
  // second listen() on Linux changes it); SO_REUSEADDR as httplib's default does.
  impl_->server.set_socket_options([m = impl_.get()](socket_t sock) {
    int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    m->listen_socket = sock;
  });
  impl_->add_routes();
}

Viewer::~Viewer() { stop(); }

int Viewer::start() {
  Impl& m = *impl_;
  if (m.bound_port >= 0) return m.bound_port;
  const int port = m.options.port == 0 ? m.server.bind_to_any_port(m.options.host)
                                       : (m.server.bind_to_port(m.options.host, m.options.port) ? m.options.port : -1);
  if (port < 0)
    throw JobError(fmt::format("egocap view: cannot listen on {}:{} (in use, or not an address of this machine)",
                               m.options.host, m.options.port));
  if (m.listen_socket >= 0) ::listen(m.listen_socket, SOMAXCONN);
  m.bound_port = port;
  m.prepare_spare_buffers();
  m.server_thread = std::thread([&m] { m.server.listen_after_bind(); });
  m.prefetch_thread = std::thread([&m] { m.prefetch_loop(); });
  // The first frame of the first sequences, which a first visit opens.
  int warm = 0;
  for (const auto& [id, q] : m.sequences)
    if (!q.frames.empty() && q.frames[0].value != 0 && warm++ < 2) m.queue_prefetch_frame(q.frames[0].value);
  return port;
}

int Viewer::port() const { return impl_->bound_port; }

void Viewer::wait() {
  if (impl_->server_thread.joinable()) impl_->server_thread.join();
}

void Viewer::stop() {
  if (!impl_) return;
  Impl& m = *impl_;
  {
    std::lock_guard lock(m.prefetch_mutex);
    m.stopping = true;
  }
  m.prefetch_cv.notify_all();
  m.server.stop();
  if (m.server_thread.joinable() && m.server_thread.get_id() != std::this_thread::get_id()) m.server_thread.join();
  if (m.prefetch_thread.joinable()) m.prefetch_thread.join();
}

Viewer::Stats Viewer::stats() const {
  return {impl_->images.size(), impl_->images.bytes(), impl_->decoded.load(), impl_->hits.load()};
}

}  // namespace egocap::viewer
