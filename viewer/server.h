#pragma once
// egocap view: a local, read-only web viewer of a label store.
//
// What it serves (cpp-httplib; the page's HTML, JavaScript and CSS are the
// files of viewer/web/, compiled into the binary: no CDN, no network):
//   /                                          sessions and sequences, stage status
//   /session/S/sequence/Q                      a sequence's timeline (opens frame 0)
//   /session/S/sequence/Q/frame/N              a frame: 8 static views, 2 fisheye views, samples
//   /static/<file>                             the page's files (only those compiled in)
//   /api/sessions                              JSON: every session, its sequences and their counts
//   /api/session/S/sequence/Q                  JSON: the sequence, one entry per frame (quality)
//   /api/session/S/sequence/Q/frame/N          JSON: the frame's views with overlay geometry
//   /api/image/F/C?w=W                         JPEG: camera C's image at frame F (store ids), W px wide
//   /api/detections/F/C                        JSON: the board corners detected in that image
//   /api/sample/ID/image?w=W                   the augmented sample's image
//   /api/sample/ID/rerender (POST)             re-renders the sample, compares it with the stored file
// S and Q are the session's and sequence's names (URL-encoded), N the frame
// index; F, C and ID are store row ids (decimal digits only). The image URLs
// the JSON names carry s=<tag of this store and start>, ignored here: ids mean
// something in one store only, and the browser caches images by URL.
//
// Overlay geometry is computed here with core's camera models, in OpenCV
// pixels of the full-resolution image (the page scales it with the image):
// the rig board's corners reprojected into each static view from the frame's
// solved rig pose (world_from_rig · rig_from_board, the studio camera's
// cam_from_world, its pinhole model), each fisheye view's 18 labels with
// their visibility (COCO's 0/1/2) and the skeleton (kLabelBones), the lens's
// measured image circle and the outline of its valid field of view
// (max_angle_rad projected at 72 azimuths).
//
// Safety: binds 127.0.0.1 unless `host` says otherwise. The store is opened
// read-only (storage::OpenOptions::read_only: SQLITE_OPEN_READONLY, the
// URI's mode=ro, and PRAGMA query_only): nothing the viewer does writes to
// it. Image files are found only through the store (frame_images rows under
// the session's root, sample rows under their job's out_dir); no part of a
// URL becomes a path, so `..`, absolute paths and encoded traversals are 404.
// An unknown name or id is 404 with a message saying what was not found; a
// request that fails (an unreadable image, a store error) is answered 404 or
// 500 with the reason, never a crash.
//
// Caching: decoded images are scaled on the server (cv::INTER_AREA) to the
// width asked for (rounded up to 160, 320, 640, 1280 or the full width) and
// encoded as JPEG (quality 90); the encoded bytes are kept in an LRU cache
// bounded by `cache_bytes` (viewer/image_cache.h); the last 20 decoded
// images are kept too (the detections of a view reuse its decode). Board detections are kept
// per (frame, camera). After a frame view is served, the images and board
// detections of the next frame are prepared on a background thread, so that
// → is answered from the caches; at start, those of the first frame of the
// first two sequences.
//
// Threading: cpp-httplib's pool of `threads` workers; the store connection is
// used under one mutex (each query is short), decoding and scaling happen
// outside it.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/geometry.h"
#include "storage/store.h"

namespace egocap::viewer {

/// The rig's board as the viewer draws it.
struct BoardGeometry {
  std::vector<Vec3> corners_in_rig_m;          ///< every pattern corner in the rig frame (metres)
  std::vector<std::array<int, 2>> edges;       ///< pairs of indices into corners_in_rig_m drawn as lines
};

/// What the viewer cannot do with core and storage alone; the CLI fills these
/// in (cli/cmd_view.cpp) from the stages that own the work. An empty hook
/// switches its feature off (the page says so).
struct Hooks {
  /// The board on the head rig of a session, in the rig frame; nullopt when
  /// the session has none the hook can read.
  std::function<std::optional<BoardGeometry>(const storage::SessionRow& session)> board;
  /// The board corners detected in one static camera's image (BGR or grey,
  /// full resolution), OpenCV pixels. `roi`, when given, is where the solved
  /// rig pose puts the board (its reprojection's box, grown by half its size
  /// and 24 px, clipped to the image), as tracking searches it. May be called
  /// from several threads at once.
  std::function<std::vector<Vec2>(const storage::SessionRow& session, const std::string& camera,
                                  const cv::Mat& image, const std::optional<cv::Rect>& roi)>
      detect_board;
  /// Re-renders stored sample `id` through augment's --rerender path and
  /// returns the encoded file's bytes; `extension` (".png", ".jpg") is the
  /// stored file's, which decides the format.
  std::function<std::string(storage::SampleId id, const std::string& extension)> rerender;
};

struct ViewerOptions {
  std::filesystem::path db;              ///< the label store (opened read-only)
  std::string host = "127.0.0.1";        ///< interface to bind; another one only when asked
  int port = 8765;                       ///< 0: any free port (Viewer::port() says which)
  int threads = 8;                       ///< HTTP worker threads, >= 1
  size_t cache_bytes = size_t{256} << 20;  ///< bound of the encoded-image cache, >= 1 MiB
  bool prefetch_next_frame = true;       ///< prepare frame N+1's images and detections after serving frame N
  Hooks hooks;
  /// InputError naming the option (`where`: e.g. "egocap view").
  void validate(const std::string& where) const;
};

/// The web viewer. Who owns what: the Viewer owns its store connection, its
/// HTTP server and its threads; destroying it stops the server and joins them.
class Viewer {
 public:
  /// Opens the store read-only (InputError naming the file when it cannot).
  explicit Viewer(ViewerOptions options);
  ~Viewer();
  Viewer(const Viewer&) = delete;
  Viewer& operator=(const Viewer&) = delete;

  /// Binds host:port and starts serving on a background thread; returns the
  /// port. JobError naming the address when it cannot bind.
  int start();
  int port() const;
  /// Blocks until stop() is called (from another thread or a signal handler's thread).
  void wait();
  /// Stops serving; idempotent.
  void stop();

  struct Stats {
    size_t cache_entries = 0, cache_bytes = 0;
    int64_t images_decoded = 0, cache_hits = 0;
  };
  Stats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The board's corners projected into a camera: cam_from_world · world_from_rig
/// applied to each corner, then core's project(); a corner the model refuses
/// (behind the camera, outside its domain) is nullopt.
std::vector<std::optional<Vec2>> project_board(const BoardGeometry& board, const CameraModel& camera,
                                               const Rigid3& cam_from_world, const Rigid3& world_from_rig);

/// The edge of an omnidirectional camera's valid field of view (rays at
/// max_angle_rad from the optical axis, `samples` azimuths), in pixels; empty
/// for a pinhole model or when no ray projects.
std::vector<Vec2> valid_fov_outline(const CameraModel& camera, int samples = 72);

}  // namespace egocap::viewer
