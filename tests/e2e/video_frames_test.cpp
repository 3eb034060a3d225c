// Fisheye views recorded as videos (core/frame_source.h): the same session
// twice, once with its fisheye views as PNG stills (the kill-checkerboard-s1
// fixture: checkerboard rig board, 8 static cameras, 640x512, 40 walk frames)
// and once with each fisheye view encoded as one mp4 (cv::VideoWriter, 'mp4v',
// as `egocap synth --video` writes them). Both go through the `egocap` binary:
// ingest, track-rig, annotate, augment, export coco --images copy. The store
// of the video session names its fisheye frames "<video>#<n>", and annotate
// (the girth fit's silhouettes), augment and the COCO export read them there.
//
// What must agree (the static views are the same stills in both sessions, so
// the rig poses are; the labels are mocap projected through the same cameras):
//   - rig poses, the decoded sizes recorded, 2D label positions and flags,
//     augmented samples' label positions and parameters (but for the source
//     frame's path): identical, row by row;
//   - visibility: annotate's one image input is the girth fit's silhouettes
//     (keyed from the fisheye frames), and the body it fits decides occlusion;
//     the codec's loss moves the fitted girths a little, and with them a few
//     borderline joints between occluded (1) and visible (2). Measured: 11 of
//     2160 label rows (and 11 of the samples' and of the COCO keypoints);
//     bound: 16;
//   - pixels: each exported COCO image and each augmented sample differs from
//     the stills session's by the codec's loss only. Measured here (mp4v at
//     OpenCV's default quality on these 640x512 fisheye frames): mean
//     |difference| 2.19 grey levels for the COCO images (worst 2.26), 1.06 for
//     the samples (worst 1.98); bounds 3.5 and 3. (That a seek lands on the
//     right frame is tests/core/frame_source_test.cpp's to show.)

#include <sys/types.h>
#include <unistd.h>

#include <algorithm>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include "core/frame_source.h"
#include "core/image_io.h"
#include "core/json_io.h"
#include "tests/capture/synth_util.h"
#include "tests/e2e/store_dump.h"
#include "tests/test_paths.h"

namespace {

namespace fs = std::filesystem;
namespace test = egocap::test;
using namespace egocap::test::e2e;

constexpr int kVideoFrames = 40;

double mean_abs_diff(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return 1e9;
  cv::Mat d;
  cv::absdiff(a, b, d);
  const cv::Scalar m = cv::mean(d);
  double s = 0;
  for (int c = 0; c < a.channels(); ++c) s += m[c];
  return s / a.channels();
}

/// A copy of `root` (links to its folders) whose walk sequence's fisheye
/// views are mp4 videos under fisheye_video/<camera>.mp4, each of the first
/// `frames` stills. Returns the views' names.
std::vector<std::string> video_session(const fs::path& root, const fs::path& dir, int frames = kVideoFrames) {
  fs::remove_all(dir);
  fs::create_directories(dir / "fisheye_video");
  for (const auto& e : fs::directory_iterator(root))
    if (e.path().filename() != "session.json") fs::create_symlink(fs::absolute(e.path()), dir / e.path().filename());
  nlohmann::json manifest = egocap::read_json_file(root / "session.json");
  std::vector<std::string> cams;
  for (auto& q : manifest.at("sequences")) {
    if (q.at("name") != "walk") continue;
    const double fps = q.value("frame_rate_hz", 30.0);
    for (auto& [cam, view] : q.at("fisheye_views").items()) {
      egocap::FrameSource stills =
          egocap::FrameSource::image_sequence(root / view.at("images").get<std::string>(), view.value("first_index", 0));
      const std::string rel = "fisheye_video/" + cam + ".mp4";
      cv::VideoWriter w;
      for (int i = 0; i < frames; ++i) {
        egocap::FrameStatus st{};
        const cv::Mat bgr = stills.read(i, &st);
        EXPECT_EQ(st, egocap::FrameStatus::kOk) << cam << " frame " << i;
        if (!w.isOpened()) {
          EXPECT_TRUE(w.open((dir / rel).string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps, bgr.size()));
        }
        w.write(bgr);
      }
      w.release();
      view = nlohmann::json{{"video", rel}};
      cams.push_back(cam);
    }
  }
  egocap::write_json_file(dir / "session.json", manifest);
  return cams;
}

struct PipelineRun {
  fs::path db, samples, coco;
};

/// ingest, track-rig, annotate, augment, export coco --images copy; false (a failure added) when a step fails.
bool pipeline(const fs::path& session, const fs::path& work, PipelineRun& run) {
  const fs::path log = work / "cli.log";
  fs::create_directories(work);
  run = {work / "labels.db", work / "samples", work / "coco"};
  const std::string db = run.db.string();
  const double offset = egocap::read_json_file(session / "truth/mocap.json")
                            .at("sequences").at("walk").at("mocap_offset_s").get<double>();
  const std::vector<std::vector<std::string>> steps = {
      {"ingest", session.string(), "--db", db},
      {"track-rig", "--db", db},
      {"annotate", "--db", db, "--mapping", "captury", "--units", "mm", "--axes", "zxy", "--mocap-offset",
       fmt::format("{:.9f}", offset)},
      // --truth-masks: both sessions recolour the same garment regions, so the
      // samples differ by the codec's loss alone (keyed from the images, the
      // garments' clusters move with that loss: 12 grey levels at worst).
      {"augment", "--db", db, "--out", run.samples.string(), "--per-frame", "1", "--threads", "2", "--seed", "7",
       "--truth-masks"},
      {"export", "coco", "--db", db, "--out", run.coco.string(), "--images", "copy"}};
  for (const auto& args : steps) {
    const int rc = run_cli(args, log);
    if (rc != 0) {
      ADD_FAILURE() << session << ": " << args[0] << " exit " << rc << "\n" << test::read_text(log);
      return false;
    }
  }
  return true;
}

/// Rows of `a` and `b` must agree in every column but `visibility_column`
/// (a failure names the row); returns how many rows differ there.
int visibility_changes(const std::vector<std::vector<std::string>>& a, const std::vector<std::vector<std::string>>& b,
                       size_t visibility_column) {
  EXPECT_EQ(b.size(), a.size());
  int changed = 0;
  for (size_t r = 0; r < std::min(a.size(), b.size()); ++r) {
    auto ra = a[r], rb = b[r];
    changed += ra.at(visibility_column) != rb.at(visibility_column) ? 1 : 0;
    ra.erase(ra.begin() + static_cast<std::ptrdiff_t>(visibility_column));
    rb.erase(rb.begin() + static_cast<std::ptrdiff_t>(visibility_column));
    EXPECT_EQ(rb, ra) << "row " << r;
  }
  return changed;
}

std::vector<std::vector<std::string>> rows(const fs::path& db, const std::string& sql) {
  Db d(db, SQLITE_OPEN_READONLY);
  return query(d.h, sql);
}

TEST(VideoFrames, FisheyeVideosGiveTheLabelsOfTheirStills) {
  const fs::path stills = test::fixture_session("kill-checkerboard-s1");
  ASSERT_TRUE(fs::exists(stills / "session.json"));
  const fs::path work = fs::path(EGOCAP_TEST_TMP) / fmt::format("video_frames_{}", ::getpid());
  fs::remove_all(work);
  const fs::path videos = work / "video_session";
  const std::vector<std::string> cams = video_session(stills, videos);
  ASSERT_EQ(cams.size(), 2u);

  PipelineRun a, b;
  ASSERT_TRUE(pipeline(stills, work / "stills", a));
  ASSERT_TRUE(pipeline(videos, work / "videos", b));

  // The store names the fisheye frames "<video>#<n>", every one ok.
  const auto fisheye = rows(b.db,
                            "SELECT c.name, f.frame_index, i.image_path, i.status FROM frame_images i "
                            "JOIN cameras c ON c.id = i.camera_id JOIN frames f ON f.id = i.frame_id "
                            "WHERE c.kind = 'fisheye' ORDER BY 1, 2");
  ASSERT_EQ(fisheye.size(), 2u * kVideoFrames);
  for (const auto& r : fisheye) {
    const std::string name = r.at(0).substr(1, r.at(0).size() - 2);
    EXPECT_EQ(r.at(2), fmt::format("'fisheye_video/{}.mp4#{}'", name, r.at(1))) << r.at(0);
    EXPECT_EQ(r.at(3), "'ok'");
  }
  // ... and every stage that read one recorded it decoded, at the lens's size.
  const std::string checks = "SELECT i.status, i.width_px, i.height_px, count(*) FROM frame_images i "
                             "JOIN cameras c ON c.id = i.camera_id WHERE c.kind = 'fisheye' GROUP BY 1, 2, 3";
  const auto checks_a = rows(a.db, checks), checks_b = rows(b.db, checks);
  EXPECT_EQ(checks_b, checks_a);
  ASSERT_EQ(checks_b.size(), 1u);
  EXPECT_EQ(checks_b[0].at(0), "'ok'");

  // Same rig poses, labels, samples (their labels and parameters).
  const std::string poses = "SELECT f.frame_index, p.* FROM rig_poses p JOIN frames f ON f.id = p.frame_id ORDER BY 1";
  EXPECT_EQ(rows(b.db, poses), rows(a.db, poses));
  const std::string labels =
      "SELECT f.frame_index, c.name, ic.name, l.label, l.u_px, l.v_px, l.visibility, l.flags FROM labels_2d l "
      "JOIN frames f ON f.id = l.frame_id JOIN cameras c ON c.id = l.camera_id "
      "JOIN cameras ic ON ic.id = l.image_camera_id ORDER BY 1, 2, 3, 4";
  const auto labels_a = rows(a.db, labels), labels_b = rows(b.db, labels);
  EXPECT_EQ(labels_a.size(), 3u * kVideoFrames * 18);  // left, right, right mirrored onto left
  const int label_visibility_changes = visibility_changes(labels_a, labels_b, 6);
  const std::string samples =
      "SELECT s.id, s.sample_index, f.frame_index, c.name, s.image_path, s.width_px, s.height_px, l.label, l.u_px, "
      "l.v_px, l.visibility FROM samples s JOIN frames f ON f.id = s.source_frame_id "
      "JOIN cameras c ON c.id = s.source_camera_id JOIN sample_labels l ON l.sample_id = s.id ORDER BY 1, 8";
  const auto samples_a = rows(a.db, samples), samples_b = rows(b.db, samples);
  EXPECT_EQ(samples_a.size(), 3u * kVideoFrames * 18);
  const int sample_visibility_changes = visibility_changes(samples_a, samples_b, 10);
  // A sample's parameters name its source frame (the still, or "<video>#<n>"); all else is the same.
  const auto params_a = rows(a.db, "SELECT params_json FROM samples ORDER BY id");
  const auto params_b = rows(b.db, "SELECT params_json FROM samples ORDER BY id");
  ASSERT_EQ(params_b.size(), params_a.size());
  for (size_t k = 0; k < params_a.size(); ++k) {
    nlohmann::json pa = nlohmann::json::parse(params_a[k].at(0).substr(1, params_a[k].at(0).size() - 2));
    nlohmann::json pb = nlohmann::json::parse(params_b[k].at(0).substr(1, params_b[k].at(0).size() - 2));
    const std::string image = pb.at("source").at("image");
    EXPECT_NE(image.find(".mp4#"), std::string::npos) << image;
    EXPECT_EQ(fs::path(pa.at("source").at("image").get<std::string>()).extension(), ".png");
    pa.erase("source");
    pb.erase("source");
    EXPECT_EQ(pb, pa) << "sample " << k;
  }

  // COCO: the same annotations; each image a PNG of the decoded video frame (not a link to "<video>#<n>").
  const nlohmann::json coco_a = egocap::read_json_file(a.coco / "train.json");
  const nlohmann::json coco_b = egocap::read_json_file(b.coco / "train.json");
  ASSERT_EQ(coco_b.at("annotations").size(), coco_a.at("annotations").size());
  ASSERT_EQ(coco_a.at("annotations").size(), 3u * kVideoFrames);
  int coco_visibility_changes = 0;
  for (size_t k = 0; k < coco_a.at("annotations").size(); ++k) {
    const auto& ka = coco_a["annotations"][k].at("keypoints");
    const auto& kb = coco_b["annotations"][k].at("keypoints");
    ASSERT_EQ(kb.size(), ka.size());
    for (size_t i = 0; i < ka.size(); ++i) {
      if (i % 3 == 2) {
        coco_visibility_changes += kb[i] != ka[i] ? 1 : 0;
      } else {
        EXPECT_EQ(kb[i], ka[i]) << "annotation " << k << ", value " << i;
      }
    }
  }
  double worst_coco = 0, sum_coco = 0;
  for (size_t k = 0; k < coco_a.at("images").size(); ++k) {
    const std::string fa = coco_a["images"][k].at("file_name"), fb = coco_b["images"][k].at("file_name");
    EXPECT_EQ(fs::path(fb).extension(), ".png") << fb;
    EXPECT_EQ(fb.find('#'), std::string::npos) << fb;
    const double d = mean_abs_diff(egocap::read_image(b.coco / fb), egocap::read_image(a.coco / fa));
    worst_coco = std::max(worst_coco, d);
    sum_coco += d;
  }
  // Augmented samples: the same files, pixels up to the codec's loss.
  const auto files = rows(a.db, "SELECT image_path FROM samples ORDER BY id");
  ASSERT_EQ(files.size(), 3u * kVideoFrames);
  double worst_sample = 0, sum_sample = 0;
  for (const auto& r : files) {
    const std::string rel = r.at(0).substr(1, r.at(0).size() - 2);
    const double d = mean_abs_diff(egocap::read_image(b.samples / rel), egocap::read_image(a.samples / rel));
    worst_sample = std::max(worst_sample, d);
    sum_sample += d;
  }
  const double n_coco = static_cast<double>(coco_a.at("images").size());
  std::printf("video vs stills: positions identical; visibility changed in %d of %zu label rows, %d of %zu "
              "sample label rows, %d COCO keypoints; mean |pixel difference| COCO images %.2f (worst %.2f), "
              "samples %.2f (worst %.2f) grey levels\n",
              label_visibility_changes, labels_a.size(), sample_visibility_changes, samples_a.size(),
              coco_visibility_changes, sum_coco / n_coco, worst_coco, sum_sample / files.size(), worst_sample);
  EXPECT_LE(label_visibility_changes, 16);
  EXPECT_EQ(sample_visibility_changes, label_visibility_changes);
  EXPECT_EQ(coco_visibility_changes, label_visibility_changes);
  EXPECT_LT(worst_coco, 3.5);
  EXPECT_LT(worst_sample, 3.0);
  EXPECT_GT(sum_coco, 0.0);  // the frames did come through the lossy codec
  // --encode jpg: the frames and mirrored views the export writes as JPEG
  // (quality 95), the same entries otherwise, pixels within JPEG's loss of the PNGs.
  {
    const fs::path jpg = work / "coco_jpg";
    ASSERT_EQ(run_cli({"export", "coco", "--db", b.db.string(), "--out", jpg.string(), "--encode", "jpg"},
                      work / "jpg.log"),
              0)
        << test::read_text(work / "jpg.log");
    const auto coco_j = egocap::read_json_file(jpg / "train.json");
    ASSERT_EQ(coco_j.at("images").size(), coco_b.at("images").size());
    EXPECT_EQ(coco_j.at("annotations"), coco_b.at("annotations"));
    double worst_jpg = 0;
    for (size_t k = 0; k < coco_j.at("images").size(); ++k) {
      const std::string fj = coco_j["images"][k].at("file_name"), fb = coco_b["images"][k].at("file_name");
      EXPECT_EQ(fs::path(fj).extension(), ".jpg") << fj;
      EXPECT_EQ(fs::path(fj).replace_extension(), fs::path(fb).replace_extension());
      const cv::Mat pj = egocap::read_image(jpg / fj), pb = egocap::read_image(b.coco / fb);
      ASSERT_EQ(pj.size(), pb.size()) << fj;
      worst_jpg = std::max(worst_jpg, mean_abs_diff(pj, pb));
    }
    std::printf("export coco --encode jpg: %zu images, mean |pixel difference| to the PNGs at worst %.2f grey levels\n",
                coco_j.at("images").size(), worst_jpg);
    EXPECT_LT(worst_jpg, 1.0);  // 0.60 measured
    EXPECT_GT(worst_jpg, 0.0);
    EXPECT_EQ(run_cli({"export", "coco", "--db", b.db.string(), "--out", (work / "gif").string(), "--encode", "gif"},
                      work / "gif.log"),
              2);
    EXPECT_THAT(test::read_text(work / "gif.log"), testing::HasSubstr("--encode"));
  }
  std::error_code ec;
  fs::remove_all(work, ec);
}

// A video that ends before the manifest's num_frames is a manifest that
// does not describe the recording: ingest names the file and both counts,
// exits 2 and stores nothing (issue 20's bad input).
TEST(VideoFrames, AVideoShorterThanTheManifestIsRefusedAtIngest) {
  const fs::path stills = test::fixture_session("kill-checkerboard-s1");
  const fs::path work = fs::path(EGOCAP_TEST_TMP) / fmt::format("video_short_{}", ::getpid());
  fs::remove_all(work);
  const fs::path videos = work / "video_session";
  video_session(stills, videos, 10);
  const fs::path db = work / "short.db", log = work / "ingest.log";
  EXPECT_EQ(run_cli({"ingest", videos.string(), "--db", db.string()}, log), 2) << test::read_text(log);
  const std::string out = test::read_text(log);
  EXPECT_NE(out.find("fisheye_video/fisheye_left.mp4: camera 'fisheye_left' of sequence 'walk': the video has 10 "
                     "frames, but the manifest says num_frames 40"),
            std::string::npos)
      << out;
  if (fs::exists(db)) {
    EXPECT_EQ(rows(db, "SELECT COUNT(*) FROM sessions"), (std::vector<std::vector<std::string>>{{"0"}}));
  }
  fs::remove_all(work);
}

}  // namespace
