// `egocap synth --motion FILE.bvh` end to end through the binary: a BVH file
// (here the mocap recording of one synth session, as a studio's mocap system
// exports it: Y-up, millimetres, 50 Hz, with noise) drives the body of a second
// session. The CLI reads it with annotate's reader, mapping, axes and sync
// (cli/cmd_synth.cpp), and synth fits its body to the labels; the second
// session's true 3D labels must then follow the BVH's labels as annotate
// computes them, to within the fit's residual.

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "annotate/labels.h"
#include "annotate/mapping.h"
#include "annotate/mocap.h"
#include "core/json_io.h"
#include "tests/shell_command.h"
#include "tests/test_paths.h"

namespace egocap {
namespace {

namespace fs = std::filesystem;

TEST(SynthBvhMotion, TheBodyFollowsTheBvhLabelsAsAnnotateReadsThem) {
  const fs::path dir = fs::path(EGOCAP_TEST_TMP) / fmt::format("e2e_synth_bvh_{}", ::getpid());
  fs::remove_all(dir);
  const fs::path source = dir / "source", driven = dir / "driven";
  auto r = test::run_egocap(fmt::format("synth --out '{}' --frames 24 --calib-frames 0 --seed 11 --resolution 320x256",
                               source.string()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const fs::path bvh = source / "sequences/walk/mocap.bvh";
  ASSERT_TRUE(fs::exists(bvh));

  constexpr int kFrames = 10;
  r = test::run_egocap(fmt::format(
      "synth --out '{}' --motion '{}' --bvh-mapping captury --bvh-units mm --bvh-axes zxy --frames {} "
      "--calib-frames 0 --seed 12 --resolution 320x256",
      driven.string(), bvh.string(), kFrames));
  ASSERT_EQ(r.exit_code, 0) << r.output;

  // The sequence takes the file's stem; its frames are rendered.
  const nlohmann::json session = read_json_file(driven / "session.json");
  ASSERT_EQ(session["sequences"].size(), 1u);
  const nlohmann::json& seq = session["sequences"][0];
  EXPECT_EQ(seq["name"], "mocap");
  EXPECT_EQ(seq["num_frames"], kFrames);
  const double rate_hz = seq["frame_rate_hz"].get<double>();
  for (int k = 0; k < kFrames; ++k)
    EXPECT_TRUE(fs::exists(driven / fmt::format("sequences/mocap/fisheye/fisheye_left/{:06d}.png", k))) << k;

  // What annotate makes of the same file at the driven session's frame times:
  // video time 0 = the clip's first sample, as the CLI syncs it.
  annotate::MocapReadOptions read;
  read.units = "mm";
  const annotate::MocapClip clip = annotate::load_mocap(bvh, read);
  const auto mapping = annotate::resolve_mapping(annotate::load_mapping("captury"), clip);
  annotate::SyncOptions sync;
  sync.mocap_offset_s = clip.start_s();
  sync.world_from_mocap = annotate::world_from_mocap_axes("zxy", "test");
  std::vector<double> times_s;
  for (int k = 0; k < kFrames; ++k) times_s.push_back(k / rate_hz);
  const auto expected = annotate::sync_labels(clip, mapping, times_s, sync, bvh.string());

  const nlohmann::json truth = read_json_file(driven / "truth/mocap/labels3d.json");
  ASSERT_EQ(truth["frames"].size(), static_cast<size_t>(kFrames));
  double sum_sq = 0, worst = 0;
  int n = 0;
  for (int k = 0; k < kFrames; ++k) {
    ASSERT_TRUE(expected[k]) << k;
    const auto& points = truth["frames"][k]["points_m"];
    ASSERT_EQ(points.size(), static_cast<size_t>(kNumLabels));
    for (int l = 0; l < kNumLabels; ++l) {
      const Vec3 p(points[l][0].get<double>(), points[l][1].get<double>(), points[l][2].get<double>());
      const double d = (p - (*expected[k])[l]).norm();
      sum_sq += d * d;
      worst = std::max(worst, d);
      ++n;
    }
  }
  const double rms = std::sqrt(sum_sq / n);

  // The control: the source session's own frames lie 0.137 s later on the same
  // clip (its mocap offset), so a driven body that ignored the file's timing,
  // or a built-in walk, would sit about a stride's fraction away.
  const nlohmann::json source_truth = read_json_file(source / "truth/walk/labels3d.json");
  double control_sq = 0;
  for (int k = 0; k < kFrames; ++k)
    for (int l = 0; l < kNumLabels; ++l)
      for (int a = 0; a < 3; ++a) {
        const double d = truth["frames"][k]["points_m"][l][a].get<double>() -
                         source_truth["frames"][k]["points_m"][l][a].get<double>();
        control_sq += d * d;
      }
  const double control_rms = std::sqrt(control_sq / n);
  // Measured (seeds 11 and 12, 10 frames): RMS 0.0270 m, worst 0.0596 m, the
  // body's fit to labels that carry 15 mm of mocap noise; control RMS 0.1193 m.
  // Bounds: 1.5x the measured figures; the control at least 3x the RMS.
  std::printf("synth --motion FILE.bvh: truth vs the BVH's labels over %d points: RMS %.4f m, worst %.4f m; "
              "vs the source session's frames (0.137 s later): RMS %.4f m\n",
              n, rms, worst, control_rms);
  EXPECT_LT(rms, 0.040);
  EXPECT_LT(worst, 0.090);
  EXPECT_GT(control_rms, 3 * rms);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace egocap
