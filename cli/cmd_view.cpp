// egocap view --db FILE [--port N] [--host 127.0.0.1] [--threads N] [--cache-mb M] [--no-prefetch]
// Serves the local web viewer (viewer/server.h) until Ctrl-C. Wiring only:
// the viewer uses core and storage; what it needs of the stages comes in as
// hooks set up here — the rig board (capture's board and rig files), board
// detection (capture's BoardDetector) and re-rendering (augment's
// rerender_sample, the --rerender path).

#include <unistd.h>

#include <atomic>
#include <csignal>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>

#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <spdlog/spdlog.h>

#include "augment/batch.h"
#include "capture/board.h"
#include "capture/board_type.h"
#include "capture/detect.h"
#include "capture/session.h"
#include "capture/track.h"
#include "cli/checks.h"
#include "cli/registry.h"
#include "core/error.h"
#include "viewer/server.h"

namespace {

namespace fs = std::filesystem;

/// The session's rig board in the rig frame, with the lines the page draws:
/// each tag's outline (AprilGrid) or the grid between neighbouring corners.
std::optional<egocap::viewer::BoardGeometry> board_geometry(const egocap::storage::SessionRow& row) {
  const egocap::capture::Session session = egocap::capture::read_session(row.root_path);
  const egocap::capture::Board board = egocap::capture::Board::load(session.board);
  const egocap::Rigid3 rig_from_board = egocap::capture::session_board_from_rig(session).inverse();
  egocap::viewer::BoardGeometry g;
  for (const egocap::Vec3& x_in_board : board.corner_points()) g.corners_in_rig_m.push_back(rig_from_board * x_in_board);
  const int n = static_cast<int>(g.corners_in_rig_m.size());
  auto edge = [&](int a, int b) {
    if (a >= 0 && b >= 0 && a < n && b < n) g.edges.push_back({a, b});
  };
  for (const auto& [a, b] : egocap::capture::board_type_info(board.type()).corner_edges(board)) edge(a, b);
  return g;
}

/// Board corners in one static view. One detector per thread and board file
/// (BoardDetector is not thread-safe; the HTTP workers live as long as the server).
std::vector<egocap::Vec2> detect_board(const egocap::storage::SessionRow& row, const std::string& /*camera*/,
                                       const cv::Mat& image, const std::optional<cv::Rect>& roi) {
  thread_local std::map<std::string, std::unique_ptr<egocap::capture::BoardDetector>> detectors;
  auto& d = detectors[row.root_path];
  if (!d) {
    const egocap::capture::Session session = egocap::capture::read_session(row.root_path);
    d = std::make_unique<egocap::capture::BoardDetector>(egocap::capture::Board::load(session.board));
  }
  std::vector<egocap::Vec2> out;
  for (const auto& c : (roi ? d->detect(image, *roi) : d->detect(image)).corners) out.push_back(c.uv_px);
  return out;
}

/// augment --rerender into a temporary file; its bytes.
std::string rerender(const fs::path& db, egocap::storage::SampleId id, const std::string& extension) {
  static std::atomic<int> counter{0};
  const fs::path tmp = fs::temp_directory_path() /
                       fmt::format("egocap-view-{}-{}-{}{}", ::getpid(), id.value, counter++, extension);
  struct Remove {
    fs::path p;
    ~Remove() {
      std::error_code ec;
      fs::remove(p, ec);
    }
  } remove{tmp};
  egocap::augment::rerender_sample(db, id, tmp);
  std::ifstream in(tmp, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void register_view(CLI::App& root) {
  CLI::App* cmd = root.add_subcommand(
      "view", "Serve a local, read-only web viewer of a label store: sessions, frames with their overlays "
              "(board corners, reprojected board, labels, skeleton, image circle), samples");
  struct Args {
    std::string db, host = "127.0.0.1";
    int port = 8765, threads = 8, cache_mb = 256;
    bool no_prefetch = false;
  };
  static Args a;  // CLI11 binds options to storage that outlives parse()
  cmd->add_option("--db", a.db, "the label store (SQLite), opened read-only")->required();
  cmd->add_option("--port", a.port, "TCP port (0: any free port; the URL is printed)")->check(egocap::cli::integer_in(0, 65535));
  cmd->add_option("--host", a.host, "interface to listen on (default 127.0.0.1: this machine only)");
  cmd->add_option("--threads", a.threads, "HTTP worker threads")->check(egocap::cli::integer_in(1, 256));
  cmd->add_option("--cache-mb", a.cache_mb, "bound of the scaled-image cache, MiB")->check(egocap::cli::integer_in(1, 65536));
  cmd->add_flag("--no-prefetch", a.no_prefetch,
                "prepare nothing ahead (by default the next frame's images and detections are, after each frame view)");
  cmd->callback([] {
    egocap::viewer::ViewerOptions o;
    o.db = a.db;
    o.host = a.host;
    o.port = a.port;
    o.threads = a.threads;
    o.cache_bytes = static_cast<size_t>(a.cache_mb) << 20;
    o.prefetch_next_frame = !a.no_prefetch;
    o.hooks.board = board_geometry;
    o.hooks.detect_board = detect_board;
    const fs::path db = a.db;
    o.hooks.rerender = [db](egocap::storage::SampleId id, const std::string& ext) { return rerender(db, id, ext); };
    if (a.host != "127.0.0.1" && a.host != "localhost" && a.host != "::1")
      spdlog::warn("view: listening on {}: anyone who can reach this machine there can read the store's images", a.host);
    // SIGINT/SIGTERM are taken by sigwait below: block them before any thread starts.
    sigset_t signals;
    sigemptyset(&signals);
    sigaddset(&signals, SIGINT);
    sigaddset(&signals, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &signals, nullptr);
    // The HTTP workers are the parallelism: OpenCV's own pool (cv::resize)
    // inside each of them only oversubscribes the cores (augment does the same).
    cv::setNumThreads(1);
    // Each image a view decodes is a few MB of fresh buffers, which glibc
    // would mmap and unmap one by one; on these VMs a first pass over a fresh
    // 4 MB buffer (a colour conversion of a 1280x1024 frame) took 14-23 ms in
    // a micro-benchmark, 0.4 ms over a kept one. augment's setting keeps them
    // in the heap. (bench/viewer.sh
    // under the shared machine's load: 420-640 ms for a frame never shown,
    // too noisy to credit this with a figure.)
    egocap::augment::tune_allocator_for_batch();
    egocap::viewer::Viewer viewer(o);
    const int port = viewer.start();
    std::cout << fmt::format("view: serving {} on http://{}:{}/ (Ctrl-C stops)", a.db, a.host, port) << std::endl;
    int sig = 0;
    sigwait(&signals, &sig);
    viewer.stop();
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(95, register_view);
