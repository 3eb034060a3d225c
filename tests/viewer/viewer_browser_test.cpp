// Issue 21's browser check: `egocap view` on a free loopback port against a
// store made from the walk-aprilgrid-s1 fixture (3 frames, 8 static cameras
// at 1280x1024, 2 fisheye cameras), driven by Debian's chromium (headless)
// through puppeteer-core (tests/viewer/viewer_browser_check.cjs): a frame
// opens, the overlays are on the canvases' pixels (and leave them when
// toggled off), → shows the next frame, a screenshot is saved under
// <build>/test-tmp/viewer_browser/, and nothing is logged as an error.
//
// The store: `egocap ingest`, then the session's rig poses and 2D labels from
// its truth/ (written through the storage API), which costs 1-2 s where
// track-rig and annotate would cost 6-8 s; the board detections the page
// draws are the viewer's own (capture's detector, through egocap view's hook).
//
// What it needs is installed by scripts/setup.sh: chromium, nodejs and
// puppeteer-core (npm, into <build>/node). A missing one fails the test.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <regex>
#include <string>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/camera_io.h"
#include "core/json_io.h"
#include "storage/store.h"
#include "tests/shell_command.h"
#include "tests/test_paths.h"

namespace egocap {
namespace {

namespace fs = std::filesystem;
using namespace egocap::storage;

using Result = test::ShellResult;

Result run(const std::string& cmd) {
  return test::run_shell(cmd);
}

/// `egocap view` as a child process; its first line of output names the port.
struct ViewProcess {
  pid_t pid = -1;
  int out_fd = -1;
  int port = 0;
  std::string output;

  bool start(const fs::path& db, int port_to_use) {
    const std::string port_arg = std::to_string(port_to_use);
    int fds[2];
    if (pipe(fds) != 0) return false;
    pid = fork();
    if (pid == 0) {
      dup2(fds[1], STDOUT_FILENO);
      dup2(fds[1], STDERR_FILENO);
      close(fds[0]);
      close(fds[1]);
      execl(EGOCAP_CLI, EGOCAP_CLI, "view", "--db", db.c_str(), "--port", port_arg.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    close(fds[1]);
    out_fd = fds[0];
    const std::regex url(R"(http://127\.0\.0\.1:([0-9]+)/)");
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (std::chrono::steady_clock::now() < deadline) {
      pollfd p{out_fd, POLLIN, 0};
      if (poll(&p, 1, 200) <= 0) continue;
      char buf[512];
      const ssize_t n = read(out_fd, buf, sizeof buf);
      if (n <= 0) return false;  // it exited
      output.append(buf, static_cast<size_t>(n));
      std::smatch m;
      if (std::regex_search(output, m, url)) {
        port = std::stoi(m[1]);
        return true;
      }
    }
    return false;
  }
  /// SIGTERM, then its exit status (-1 if it did not exit normally).
  int stop() {
    if (pid <= 0) return -1;
    kill(pid, SIGTERM);
    int status = 0;
    waitpid(pid, &status, 0);
    pid = -1;
    if (out_fd >= 0) close(out_fd);
    out_fd = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  ~ViewProcess() { stop(); }
};

/// A loopback port that was free a moment ago (the kernel's pick for port 0).
int free_port() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof addr;
  int port = 0;
  if (bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0 &&
      getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0)
    port = ntohs(addr.sin_port);
  close(fd);
  return port;
}

/// A command started now, its output read when finish() is called.
struct Background {
  FILE* pipe = nullptr;
  explicit Background(const std::string& cmd) : pipe(popen((cmd + " 2>&1").c_str(), "r")) {}
  Result finish() {
    Result r;
    if (!pipe) return r;
    std::array<char, 4096> buf{};
    size_t n = 0;
    while ((n = fread(buf.data(), 1, buf.size(), pipe)) > 0) r.output.append(buf.data(), n);
    const int status = pclose(pipe);
    pipe = nullptr;
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return r;
  }
  ~Background() { finish(); }
};

/// The fixture's truth written as a tracker and annotate would: rig poses, 2D labels.
void write_truth(const fs::path& db, const fs::path& session_dir) {
  Store store = Store::open(db);
  const auto sessions = store.sessions();
  ASSERT_EQ(sessions.size(), 1u);
  const SessionId session = sessions[0].id;
  const SequenceId seq = *store.find_sequence(session, "walk");
  const auto frames = store.frames(seq);
  const nlohmann::json poses = read_json_file(session_dir / "truth/walk/rig_poses.json");
  std::vector<RigPoseRow> rig;
  for (const auto& f : poses.at("frames")) {
    RigPoseRow r;
    r.frame = frames.at(f.at("frame").get<size_t>()).id;
    r.world_from_rig = rigid_from_json(f.at("world_from_rig"), "rig_poses.json");
    r.status = RigPoseStatus::kOk;
    rig.push_back(r);
  }
  store.upsert_rig_poses(rig);
  std::vector<Label2dRow> labels;
  for (const std::string cam : {"fisheye_left", "fisheye_right"}) {
    const CameraId camera = *store.find_camera(session, cam);
    const nlohmann::json truth = read_json_file(session_dir / fmt::format("truth/walk/labels2d_{}.json", cam));
    for (const auto& f : truth.at("frames")) {
      const FrameId frame = frames.at(f.at("frame").get<size_t>()).id;
      const auto& k = f.at("keypoints");
      for (int l = 0; l < kNumLabels; ++l) {
        const int v = k.at(l).at(2).get<int>();
        labels.push_back({frame, camera, std::nullopt, static_cast<Label>(l),
                          v == 0 ? Vec2(NAN, NAN) : Vec2(k.at(l).at(0).get<double>(), k.at(l).at(1).get<double>()),
                          static_cast<Visibility>(v), 0});
      }
    }
  }
  store.upsert_labels_2d(labels);
}

TEST(ViewerBrowser, FrameOverlaysDrawnArrowKeyAdvancesNoConsoleErrors) {
  const fs::path session = fs::path(test_paths::kFixtureDir) / "walk-aprilgrid-s1";
  ASSERT_TRUE(fs::exists(session / "session.json"))
      << "synth fixture walk-aprilgrid-s1 is not rendered: run through ctest (`ctest -R fixture.walk-aprilgrid-s1`)";
  const fs::path puppeteer = fs::path(EGOCAP_TEST_TMP).parent_path() / "node/node_modules/puppeteer-core";
  ASSERT_TRUE(fs::exists("/usr/bin/chromium")) << "Debian's chromium is missing: run scripts/setup.sh";
  ASSERT_TRUE(fs::exists("/usr/bin/node")) << "nodejs is missing: run scripts/setup.sh";
  ASSERT_TRUE(fs::exists(puppeteer / "package.json"))
      << puppeteer << " is missing: scripts/setup.sh installs puppeteer-core there (npm)";

  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / "viewer_browser";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path db = dir / "labels.db";
  const auto t0 = std::chrono::steady_clock::now();
  auto seconds = [](auto since) { return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count(); };
  // The browser starts first (its start is the slowest part) and waits for the viewer.
  const int port = free_port();
  ASSERT_GT(port, 0);
  const std::string url = fmt::format("http://127.0.0.1:{}/session/synth-seed1/sequence/walk/frame/0", port);
  const fs::path screenshot = dir / "frame0.png";
  Background browser(fmt::format("/usr/bin/node '{}/tests/viewer/viewer_browser_check.cjs' '{}' '{}' '{}'",
                                 EGOCAP_SOURCE_DIR, puppeteer.string(), url, screenshot.string()));
  const Result ingest = run(fmt::format("'{}' -q ingest '{}' --db '{}'", EGOCAP_CLI, session.string(), db.string()));
  ASSERT_EQ(ingest.exit_code, 0) << ingest.output;
  write_truth(db, session);
  if (HasFatalFailure()) return;
  // Augmented samples, for the re-render through augment's own code path.
  const Result augment = run(fmt::format("'{}' -q augment --db '{}' --out '{}' --per-frame 1 --threads 2 --seed 7",
                                         EGOCAP_CLI, db.string(), (dir / "samples").string()));
  ASSERT_EQ(augment.exit_code, 0) << augment.output;
  const double store_s = seconds(t0);
  ViewProcess view;
  ASSERT_TRUE(view.start(db, port)) << "egocap view did not print its URL:\n" << view.output;
  ASSERT_EQ(view.port, port);
  const Result check = browser.finish();
  std::printf("store %.2f s, all %.2f s; viewer_browser_check.cjs: %s\n", store_s, seconds(t0), check.output.c_str());
  EXPECT_EQ(check.exit_code, 0) << check.output;
  EXPECT_TRUE(fs::exists(screenshot) && fs::file_size(screenshot) > 10000) << screenshot;
  // The re-render button's request: egocap view's hook runs augment's
  // --rerender path (augment::rerender_sample); its bytes equal the file's.
  const std::string post = fmt::format(
      "/usr/bin/python3 -c \"import http.client, sqlite3, sys\n"
      "sample = sqlite3.connect('file:{}?mode=ro', uri=True).execute('SELECT min(id) FROM samples').fetchone()[0]\n"
      "c = http.client.HTTPConnection('127.0.0.1', {}, timeout=60)\n"
      "c.request('POST', '/api/sample/%d/rerender' % sample)\n"
      "sys.stdout.write(c.getresponse().read().decode())\"",
      db.string(), port);
  const Result rerender = run(post);
  ASSERT_EQ(rerender.exit_code, 0) << rerender.output;
  const nlohmann::json r = nlohmann::json::parse(rerender.output, nullptr, false);
  ASSERT_FALSE(r.is_discarded()) << rerender.output;
  std::printf("re-render: %s\n", rerender.output.c_str());
  EXPECT_EQ(r.value("identical", false), true) << rerender.output;
  EXPECT_GT(r.value("rerendered_bytes", 0), 10000) << rerender.output;
  EXPECT_EQ(view.stop(), 0) << "egocap view did not stop cleanly on SIGTERM:\n" << view.output;
}

}  // namespace
}  // namespace egocap
