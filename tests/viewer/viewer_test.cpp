// The web viewer (viewer/server.h) over a small store written through the
// storage API (1 static and 1 fisheye camera, 3 frames, 160x120 PNGs, one
// sample), served on a free loopback port and asked over raw sockets, so
// that the request targets reach the server exactly as written (a client
// library might normalise `..`). Light on purpose: this tier also runs under
// ASan + UBSan.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "core/camera_io.h"
#include "core/error.h"
#include "core/image_io.h"
#include "storage/store.h"
#include "tests/test_paths.h"
#include "viewer/image_cache.h"
#include "viewer/server.h"

namespace egocap::viewer {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;
using namespace egocap::storage;

struct Reply {
  int status = 0;
  std::string body;
};

/// One HTTP/1.1 request with the target sent as given; "Connection: close".
Reply http(int port, const std::string& method, const std::string& target) {
  Reply r;
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return r;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    ::close(fd);
    return r;
  }
  const std::string req = fmt::format("{} {} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 0\r\nConnection: close\r\n\r\n",
                                      method, target);
  if (::send(fd, req.data(), req.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(req.size())) {
    ::close(fd);
    return r;
  }
  std::string all;
  char buf[16384];
  for (ssize_t n; (n = ::recv(fd, buf, sizeof buf, 0)) > 0;) all.append(buf, static_cast<size_t>(n));
  ::close(fd);
  if (all.rfind("HTTP/1.1 ", 0) != 0 || all.size() < 12) return r;
  r.status = std::stoi(all.substr(9, 3));
  const size_t head_end = all.find("\r\n\r\n");
  if (head_end != std::string::npos) r.body = all.substr(head_end + 4);
  return r;
}
Reply get(int port, const std::string& target) { return http(port, "GET", target); }

std::string file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

/// A store of one session whose files live under `dir`.
struct Scene {
  fs::path dir, db, sample_file;
  SampleId sample;
  CameraId static_cam, fisheye;
  Rigid3 cam_from_world, world_from_rig;
  BoardGeometry board;
  CameraModel pinhole;
};

Scene make_scene(const std::string& name) {
  Scene s;
  s.dir = fs::path(EGOCAP_TEST_TMP) / "viewer" / name;
  fs::remove_all(s.dir);
  fs::create_directories(s.dir / "session");
  s.db = s.dir / "labels.db";
  // A file beside the store that no URL may reach.
  std::ofstream(s.dir / "secret.txt") << "not for the web\n";
  Store store = Store::open(s.db);
  const SessionId session = store.upsert_session({"studio-a", (s.dir / "session").string(), {{"format", "egocap-session"}}});
  const SubjectId subject = store.upsert_subject({session, "s01", Split::kTrain});
  PinholeCamera pin;
  pin.width = 160, pin.height = 120, pin.fx = pin.fy = 150, pin.cx = 80, pin.cy = 60;
  s.pinhole = pin;
  s.cam_from_world = Rigid3(Eigen::Quaterniond::Identity(), Vec3(0, 0, 2));
  CameraRow cam{session, "cam00", CameraKind::kStatic, camera_model_to_json(s.pinhole), s.cam_from_world, std::nullopt};
  s.static_cam = store.upsert_camera(cam);
  OCamCamera ocam = load_ocam_txt(fs::path(EGOCAP_SOURCE_DIR) / "tests/core/data/ocam_viso2_640x480.txt");
  ocam.image_circle = ImageCircle{Vec2(320, 240), 230};
  CameraRow fish{session, "fisheye_left", CameraKind::kFisheye, camera_model_to_json(ocam), std::nullopt,
                 Rigid3::identity()};
  s.fisheye = store.upsert_camera(fish);
  const SequenceId seq = store.upsert_sequence({session, subject, "walk", SequenceKind::kCapture, 30.0, 3});
  const std::vector<FrameId> frames = store.upsert_frames(std::vector<FrameRow>{{seq, 0, 0.0}, {seq, 1, 1 / 30.0}, {seq, 2, 2 / 30.0}});
  std::vector<FrameImageRow> images;
  for (int i = 0; i < 3; ++i)
    for (const auto& [id, cam_name] : {std::pair{s.static_cam, "cam00"}, std::pair{s.fisheye, "fisheye_left"}}) {
      const std::string rel = fmt::format("{}/{:06d}.png", cam_name, i);
      fs::create_directories((s.dir / "session" / rel).parent_path());
      write_image(s.dir / "session" / rel, cv::Mat(120, 160, CV_8UC3, cv::Scalar(40 * i, 80, 120)));
      images.push_back({frames[i], id, rel, ImageStatus::kOk});
    }
  store.upsert_frame_images(images);
  s.world_from_rig = Rigid3(Eigen::Quaterniond::Identity(), Vec3(0.1, 0, 0));
  std::vector<RigPoseRow> poses;
  for (int i = 0; i < 3; ++i) {
    RigPoseRow p;
    p.frame = frames[i];
    p.world_from_rig = s.world_from_rig;
    p.status = i == 2 ? RigPoseStatus::kSingleView : RigPoseStatus::kOk;
    p.num_views = 1, p.num_corners = 4, p.rms_px = 0.1;
    poses.push_back(p);
  }
  store.upsert_rig_poses(poses);
  std::vector<Label2dRow> labels;
  for (int i = 0; i < 3; ++i)
    for (int l = 0; l < kNumLabels; ++l)
      labels.push_back({frames[i], s.fisheye, std::nullopt, static_cast<Label>(l), Vec2(100 + 10 * l, 200 + i),
                        l % 3 == 0 ? Visibility::kOccluded : Visibility::kVisible, 0});
  store.upsert_labels_2d(labels);
  const JobResume job = store.begin_or_resume_job("augment test", {{"out_dir", (s.dir / "samples").string()}});
  SampleRow smp;
  smp.source_frame = frames[1];
  smp.source_camera = s.fisheye;
  smp.job = job.id;
  smp.job_seed = 7;
  smp.params = {{"gamma", 1.5}};
  smp.image_path = "walk/000001_own_0.png";
  smp.width_px = 160, smp.height_px = 120;
  smp.labels = {{Label::kHead, Vec2(10, 20), Visibility::kVisible}};
  s.sample = store.upsert_samples(std::vector<SampleRow>{smp}).at(0);
  s.sample_file = s.dir / "samples" / smp.image_path;
  fs::create_directories(s.sample_file.parent_path());
  write_image(s.sample_file, cv::Mat(120, 160, CV_8UC3, cv::Scalar(0, 200, 0)));
  s.board.corners_in_rig_m = {Vec3(0, 0, 0), Vec3(0.1, 0, 0), Vec3(0.1, 0.1, 0), Vec3(0, 0.1, 0)};
  s.board.edges = {{0, 1}, {1, 2}, {2, 3}, {3, 0}};
  return s;
}

ViewerOptions options_for(const Scene& s) {
  ViewerOptions o;
  o.db = s.db;
  o.port = 0;
  o.threads = 4;
  o.hooks.board = [b = s.board](const SessionRow&) { return std::optional<BoardGeometry>(b); };
  o.hooks.detect_board = [](const SessionRow&, const std::string&, const cv::Mat&, const std::optional<cv::Rect>&) {
    return std::vector<Vec2>{Vec2(1, 2), Vec2(3, 4)};
  };
  const fs::path file = s.sample_file;
  o.hooks.rerender = [file](SampleId, const std::string&) { return file_bytes(file); };
  return o;
}

class WebViewer : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scene_ = new Scene(make_scene("server"));
    viewer_ = new Viewer(options_for(*scene_));
    port_ = viewer_->start();
  }
  static void TearDownTestSuite() {
    delete viewer_;
    delete scene_;
  }
  static Scene* scene_;
  static Viewer* viewer_;
  static int port_;
};
Scene* WebViewer::scene_ = nullptr;
Viewer* WebViewer::viewer_ = nullptr;
int WebViewer::port_ = 0;

constexpr const char* kFrame1 = "/api/session/studio-a/sequence/walk/frame/1";

TEST_F(WebViewer, FrameViewCarriesOverlaysProjectedWithCoreCameras) {
  const Reply r = get(port_, kFrame1);
  ASSERT_EQ(r.status, 200) << r.body;
  const auto j = nlohmann::json::parse(r.body);
  EXPECT_EQ(j["index"], 1);
  EXPECT_EQ(j["rig_pose"]["status"], "ok");
  ASSERT_EQ(j["static_views"].size(), 1u);
  const auto& v = j["static_views"][0];
  ASSERT_EQ(v["board"].size(), 4u);
  for (size_t k = 0; k < 4; ++k) {
    const auto uv = project(scene_->pinhole, scene_->cam_from_world * (scene_->world_from_rig * scene_->board.corners_in_rig_m[k]));
    ASSERT_TRUE(uv);
    EXPECT_NEAR(v["board"][k][0].get<double>(), uv->x(), 1e-9);
    EXPECT_NEAR(v["board"][k][1].get<double>(), uv->y(), 1e-9);
  }
  EXPECT_EQ(j["board_edges"].size(), 4u);
  const auto& f = j["fisheye_views"][0];
  ASSERT_EQ(f["labels"].size(), static_cast<size_t>(kNumLabels));
  EXPECT_EQ(f["labels"][3]["visibility"], 1);
  EXPECT_EQ(f["labels"][4]["visibility"], 2);
  EXPECT_DOUBLE_EQ(f["labels"][4]["u"].get<double>(), 140);
  EXPECT_EQ(f["image_circle"]["r"], 230);
  EXPECT_GT(f["fov_outline"].size(), 60u);
  EXPECT_EQ(f["samples"].size(), 1u);
  EXPECT_EQ(j["bones"].size(), 17u);

  const Reply image = get(port_, v["image"].get<std::string>());
  EXPECT_EQ(image.status, 200);
  EXPECT_EQ(image.body.substr(0, 3), "\xff\xd8\xff");  // a JPEG
  const Reply d = get(port_, v["detections"].get<std::string>());
  ASSERT_EQ(d.status, 200) << d.body;
  EXPECT_EQ(nlohmann::json::parse(d.body)["corners"].size(), 2u);
  const Reply seq = get(port_, "/api/session/studio-a/sequence/walk");
  ASSERT_EQ(seq.status, 200);
  const auto q = nlohmann::json::parse(seq.body);
  EXPECT_EQ(q["frames"].size(), 3u);
  EXPECT_EQ(q["frames"][2]["rig"], "single_view");
  EXPECT_EQ(q["frames"][1]["samples"], 1);
  EXPECT_EQ(q["rig"]["single_view"], 1);
  EXPECT_EQ(get(port_, "/session/studio-a/sequence/walk/frame/2").status, 200);
  EXPECT_EQ(get(port_, "/static/app.js").status, 200);
}

TEST_F(WebViewer, TraversalsAndAbsolutePathsAre404) {
  for (const char* target :
       {"/static/../secret.txt", "/static/..%2fsecret.txt", "/static/%2e%2e/%2e%2e/secret.txt",
        "/static/%2e%2e%2f%2e%2e%2fsecret.txt", "/static/%252e%252e%252fsecret.txt", "/static/..\\secret.txt",
        "/../../../etc/passwd", "/%2e%2e/%2e%2e/etc/passwd", "//etc/passwd", "/etc/passwd", "/static//etc/passwd",
        "/static/%2fetc%2fpasswd", "/api/image/../../secret.txt", "/api/image/1/..%2f..%2fsecret.txt",
        "/api/image/%2e%2e/1", "/api/sample/..%2f1/image", "/session/..%2f..%2fetc/sequence/walk/frame/0",
        "/session/studio-a/sequence/walk/frame/..%2f..%2f1", "/static/index.html/../../secret.txt"}) {
    const Reply r = get(port_, target);
    EXPECT_EQ(r.status, 404) << target << ": " << r.body;
    EXPECT_THAT(r.body, Not(HasSubstr("not for the web"))) << target;
    EXPECT_THAT(r.body, Not(HasSubstr("root:"))) << target;
  }
}

TEST_F(WebViewer, BadIdsAre404WithAMessage) {
  for (const auto& [target, says] : std::vector<std::pair<std::string, std::string>>{
           {"/api/image/999/1", "no frame with id 999"},
           {"/api/image/0/1", "no frame"},
           {"/api/image/-1/1", "no frame"},
           {"/api/image/99999999999999999999999/1", "no frame"},
           {"/api/image/1/999", "no camera with id 999"},
           {"/api/image/1/1?w=abc", "bad width"},
           {"/api/detections/1/2", "not a static camera"},
           {"/api/sample/999/image", "no sample with id 999"},
           {"/api/sample/abc/image", "no sample"},
           {"/api/session/nope/sequence/walk/frame/0", "no session named 'nope'"},
           {"/api/session/studio-a/sequence/nope/frame/0", "no sequence named 'nope'"},
           {"/api/session/studio-a/sequence/walk/frame/3", "has no frame 3"},
           {"/api/session/studio-a/sequence/walk/frame/-1", "has no frame -1"},
           {"/api/session/studio-a/sequence/walk/frame/1e3", "has no frame"},
           {"/session/studio-a/sequence/walk/frame/9", "has no frame 9"},
           {"/session/nope", "no session named"},
           {"/static/nope.js", "no file"},
           {"/nope", "not found"}}) {
    const Reply r = get(port_, target);
    EXPECT_EQ(r.status, 404) << target;
    EXPECT_THAT(r.body, HasSubstr(says)) << target;
  }
  EXPECT_EQ(http(port_, "POST", "/api/sample/999/rerender").status, 404);
}

// A fisheye view recorded as a video: the store names its frames
// "<video>#<n>" (core/frame_source.h) and the viewer shows frame n of it.
// Each of the 3 frames is one flat colour, 60 grey levels apart in two
// channels; through mp4v and the viewer's JPEG the mean colour of each frame
// shown stays within 4.0 grey levels of the one written (measured; bound 5).
TEST(WebViewerVideo, FisheyeVideoFramesAreShownFromTheirVideo) {
  Scene s = make_scene("video");
  const auto colour = [](int i) { return cv::Scalar(30 + 60 * i, 200 - 60 * i, 90); };
  {
    cv::VideoWriter w((s.dir / "session" / "fisheye_left.mp4").string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'),
                      30.0, cv::Size(160, 120));
    ASSERT_TRUE(w.isOpened());
    for (int i = 0; i < 3; ++i) w.write(cv::Mat(120, 160, CV_8UC3, colour(i)));
  }
  {
    Store store = Store::open(s.db);
    const SessionId session = store.upsert_session({"studio-a", (s.dir / "session").string(), {{"format", "egocap-session"}}});
    const SubjectId subject = store.upsert_subject({session, "s01", Split::kTrain});
    const SequenceId seq = store.upsert_sequence({session, subject, "walk", SequenceKind::kCapture, 30.0, 3});
    const std::vector<FrameId> frames =
        store.upsert_frames(std::vector<FrameRow>{{seq, 0, 0.0}, {seq, 1, 1 / 30.0}, {seq, 2, 2 / 30.0}});
    std::vector<FrameImageRow> images;
    for (int i = 0; i < 3; ++i) images.push_back({frames[i], s.fisheye, fmt::format("fisheye_left.mp4#{}", i), ImageStatus::kOk});
    store.upsert_frame_images(images);
  }
  Viewer viewer(options_for(s));
  const int port = viewer.start();
  double worst = 0;
  for (const int i : {2, 0, 1}) {  // out of order: each read seeks
    const Reply r = get(port, fmt::format("/api/session/studio-a/sequence/walk/frame/{}", i));
    ASSERT_EQ(r.status, 200) << r.body;
    const std::string url = nlohmann::json::parse(r.body)["fisheye_views"][0]["image"];
    const Reply image = get(port, url);
    ASSERT_EQ(image.status, 200) << image.body;
    const cv::Mat jpeg = cv::imdecode(std::vector<uchar>(image.body.begin(), image.body.end()), cv::IMREAD_COLOR);
    ASSERT_FALSE(jpeg.empty());
    const cv::Scalar got = cv::mean(jpeg), want = colour(i);
    for (int c = 0; c < 3; ++c) worst = std::max(worst, std::abs(got[c] - want[c]));
  }
  std::printf("video frames in the viewer: mean colour within %.2f grey levels of the colour written\n", worst);
  EXPECT_LT(worst, 5.0);
}

TEST_F(WebViewer, FiftyConcurrentFrameRequestsAllSucceed) {
  const auto frame = nlohmann::json::parse(get(port_, kFrame1).body);
  const std::string fisheye_image = frame["fisheye_views"][0]["image"];
  std::atomic<int> ok{0};
  std::vector<std::string> failures(50);
  std::vector<std::thread> clients;
  for (int i = 0; i < 50; ++i)
    clients.emplace_back([&, i] {
      // Frame views of every frame and the images they name, interleaved.
      const std::string target = i % 2 ? fmt::format("/api/session/studio-a/sequence/walk/frame/{}", i % 3)
                                       : fisheye_image;
      const Reply r = get(port_, target);
      if (r.status == 200 && !r.body.empty()) ++ok;
      else failures[i] = fmt::format("{}: {} {}", target, r.status, r.body);
    });
  for (auto& t : clients) t.join();
  EXPECT_EQ(ok.load(), 50) << ::testing::PrintToString(failures);
}

TEST_F(WebViewer, RerenderComparesBytesWithTheStoredFile) {
  const Reply r = http(port_, "POST", fmt::format("/api/sample/{}/rerender", scene_->sample.value));
  ASSERT_EQ(r.status, 200) << r.body;
  const auto j = nlohmann::json::parse(r.body);
  EXPECT_TRUE(j["identical"].get<bool>());
  EXPECT_EQ(j["stored_bytes"], fs::file_size(scene_->sample_file));
  EXPECT_EQ(get(port_, fmt::format("/api/sample/{}/image?w=160", scene_->sample.value)).status, 200);
}

TEST_F(WebViewer, ADifferentRenderIsReportedWithItsFirstDifferentByte) {
  const Scene s = make_scene("rerender_differs");
  ViewerOptions o = options_for(s);
  o.hooks.rerender = [file = s.sample_file](SampleId, const std::string&) {
    std::string b = file_bytes(file);
    b[100] = static_cast<char>(b[100] ^ 1);
    return b;
  };
  o.hooks.detect_board = nullptr;
  Viewer viewer(o);
  const int port = viewer.start();
  const auto j = nlohmann::json::parse(http(port, "POST", fmt::format("/api/sample/{}/rerender", s.sample.value)).body);
  EXPECT_FALSE(j["identical"].get<bool>());
  EXPECT_EQ(j["first_difference"], 100);
  // Without a detection hook the frame names no detections and the endpoint says why.
  const auto f = nlohmann::json::parse(get(port, kFrame1).body);
  EXPECT_TRUE(f["static_views"][0]["detections"].is_null());
  EXPECT_THAT(get(port, "/api/detections/2/1").body, HasSubstr("not available"));
}

TEST_F(WebViewer, AStoreIsByteForByteUnchangedAfterASessionOfRequests) {
  const Scene s = make_scene("read_only");
  const fs::path wal = s.db.string() + "-wal";
  ASSERT_FALSE(fs::exists(wal));  // the writer closed: checkpointed, no WAL left
  const std::string before = file_bytes(s.db);
  {
    Viewer viewer(options_for(s));
    const int port = viewer.start();
    for (const std::string target : {"/", "/api/sessions", "/api/session/studio-a/sequence/walk", kFrame1,
                                     "/api/session/studio-a/sequence/walk/frame/0", "/api/image/1/1?w=160",
                                     "/api/detections/1/1", "/api/sample/1/image", "/nope"})
      EXPECT_NE(get(port, target).status, 0) << target;
    EXPECT_EQ(http(port, "POST", "/api/sample/1/rerender").status, 200);
  }
  EXPECT_EQ(file_bytes(s.db), before);
  // A reader may leave an empty WAL (SQLite makes one to share the index); no frame was written to it.
  EXPECT_TRUE(!fs::exists(wal) || fs::file_size(wal) == 0);
  // The connection the viewer uses refuses writes.
  OpenOptions ro;
  ro.read_only = true;
  Store store = Store::open(s.db, ro);
  EXPECT_THROW(store.exec("DELETE FROM samples"), std::exception);
}

TEST_F(WebViewer, BadOptionsAndMissingStoresAreInputErrors) {
  ViewerOptions o;
  EXPECT_THROW(o.validate("view"), InputError);
  o.db = fs::path(EGOCAP_TEST_TMP) / "viewer" / "no-such.db";
  o.port = 70000;
  EXPECT_THROW(o.validate("view"), InputError);
  o.port = 0;
  EXPECT_THROW(Viewer{o}, InputError);  // read-only never creates a store
  EXPECT_FALSE(fs::exists(o.db));
}

TEST_F(WebViewer, EvictsTheLeastRecentlyUsedPastItsBound) {
  ImageCache cache(10);
  auto bytes = [](size_t n) { return std::make_shared<const std::string>(n, 'x'); };
  cache.put("a", bytes(4));
  cache.put("b", bytes(4));
  ASSERT_TRUE(cache.get("a"));  // a is now the most recent
  cache.put("c", bytes(4));     // 12 > 10: b goes
  EXPECT_TRUE(cache.get("a"));
  EXPECT_FALSE(cache.get("b"));
  EXPECT_TRUE(cache.get("c"));
  EXPECT_EQ(cache.bytes(), 8u);
  cache.put("huge", bytes(11));  // larger than the bound: not kept
  EXPECT_FALSE(cache.get("huge"));
  cache.put("a", bytes(2));  // replacing an entry counts its new size
  EXPECT_EQ(cache.bytes(), 6u);
}

TEST_F(WebViewer, ValidFieldOfViewOutlineLiesAtTheBoundAngle) {
  const OCamCamera cam = load_ocam_txt(fs::path(EGOCAP_SOURCE_DIR) / "tests/core/data/ocam_viso2_640x480.txt");
  const auto outline = valid_fov_outline(cam, 36);
  ASSERT_EQ(outline.size(), 36u);
  for (const Vec2& uv : outline) {
    const auto ray = cam.unproject(uv);
    ASSERT_TRUE(ray);
    EXPECT_NEAR(std::acos(ray->normalized().z()), cam.max_angle_rad, 1e-4);
  }
  EXPECT_TRUE(valid_fov_outline(PinholeCamera{}).empty());
}

}  // namespace
}  // namespace egocap::viewer
