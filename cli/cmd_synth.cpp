// egocap synth --out DIR [options]   the software studio (synth/session_synth.h)
//
// --motion FILE.bvh is read here with annotate's mocap reader and label
// mapping (stages meet only in the CLI), turned into label tracks in the
// studio frame, and handed to synth, which fits its body to them.

#include <algorithm>
#include <iostream>
#include <regex>
#include <set>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "annotate/labels.h"
#include "annotate/mapping.h"
#include "annotate/mocap.h"
#include "cli/registry.h"
#include "core/error.h"
#include "core/log.h"
#include "synth/session_synth.h"

namespace {

namespace fs = std::filesystem;

std::vector<std::string> synth_board_names() {
  std::vector<std::string> names;
  for (const auto& b : egocap::synth::synth_boards()) names.emplace_back(b.name);
  return names;
}

egocap::synth::Motion motion_from_bvh(const fs::path& file, const std::string& mapping_name, const std::string& units,
                                      const std::string& axes, const egocap::tracker::BodyModel& body,
                                      double duration_s, double rate_hz) {
  namespace annotate = egocap::annotate;
  annotate::MocapReadOptions ro;
  ro.units = units;
  const annotate::MocapClip clip = annotate::load_mocap(file, ro);
  const auto mapping = annotate::resolve_mapping(annotate::load_mapping(mapping_name), clip);
  // The clip at the video rate from its start, as long as the session lasts:
  // annotate's own sync (video time 0 = the clip's first sample) and axes.
  annotate::SyncOptions sync;
  sync.mocap_offset_s = clip.start_s();
  sync.world_from_mocap = annotate::world_from_mocap_axes(axes, "--bvh-axes");
  const double span_s = std::min(clip.end_s() - clip.start_s(), duration_s + 1.0 / rate_hz);
  std::vector<double> times_s;
  for (int k = 0; k / rate_hz <= span_s + 1e-9; ++k) times_s.push_back(k / rate_hz);
  const auto labels = annotate::sync_labels(clip, mapping, times_s, sync, file.string());
  egocap::synth::LabelTrack track;
  track.observed.fill(true);
  for (size_t k = 0; k < times_s.size(); ++k) {
    track.times_s.push_back(times_s[k]);
    track.positions_m.push_back(*labels[k]);
  }
  double rms = 0;
  auto motion = egocap::synth::make_tracked_motion(track, body, &rms);
  spdlog::info("synth: fitted the body to {} samples of {} (RMS label residual {:.3f} m)", track.times_s.size(),
               file.string(), rms);
  return motion;
}

void register_synth(CLI::App& root) {
  static egocap::synth::SynthOptions opt;
  static std::string out, resolution = "1280x1024", motion = "walk", bvh_mapping = "captury", bvh_units = "auto",
                     bvh_axes = "zxy", mocap_units = "mm";
  static double mocap_noise = 0.015, mocap_rate = 50.0, mocap_offset = 0.137;
  CLI::App* c = root.add_subcommand("synth",
                                    "Write a synthetic studio session (static + fisheye views, calibrations, BVH mocap) "
                                    "with ground truth under truth/");
  c->add_option("--out", out, "output folder (must be empty or absent unless --force)")->required();
  c->add_flag("--force", opt.force, "replace a non-empty output folder");
  c->add_option("--frames", opt.frames, "frames per capture sequence")->capture_default_str();
  c->add_option("--calib-frames", opt.calibration_frames,
                "frames of the fisheye_calibration and hand_eye sequences (0: none)")
      ->capture_default_str();
  c->add_option("--studio-calib-frames", opt.studio_calibration_frames,
                "frames of a studio_calibration sequence, a large board carried through the volume for egocap "
                "calibrate studio (0: none)")
      ->capture_default_str();
  c->add_option("--seed", opt.seed, "random seed (same seed and options: same bytes)")->capture_default_str();
  c->add_option("--cameras", opt.cameras, "number of static cameras")->capture_default_str();
  c->add_option("--board", opt.board, "rig and calibration board type")
      ->check(CLI::IsMember(synth_board_names()))
      ->capture_default_str();
  c->add_option("--motion", motion, "walk, gesture, crouch or a .bvh file")->capture_default_str();
  c->add_option("--bvh-mapping", bvh_mapping, "label mapping of --motion FILE.bvh (annotate built-in or .json)")
      ->capture_default_str();
  c->add_option("--bvh-units", bvh_units, "units of --motion FILE.bvh (auto, m, cm, mm, ...)")->capture_default_str();
  c->add_option("--bvh-axes", bvh_axes,
                "axes of --motion FILE.bvh, as annotate's --axes: z_up, y_up (= x-zy, BVH's usual), zxy (the "
                "software studio's own export), or any signed permutation")
      ->capture_default_str();
  c->add_option("--resolution", resolution, "WxH of every camera")->capture_default_str();
  c->add_option("--noise", opt.noise_sigma, "image noise sigma, 8-bit grey levels")->capture_default_str();
  c->add_option("--mocap-noise", mocap_noise, "mocap joint noise sigma per axis, metres")->capture_default_str();
  c->add_option("--mocap-rate", mocap_rate, "mocap frame rate, Hz")->capture_default_str();
  c->add_option("--mocap-offset", mocap_offset, "mocap clock offset, seconds (>= 0): t_mocap = t_video + offset (annotate's --mocap-offset)")->capture_default_str();
  c->add_option("--mocap-world-yaw", opt.mocap.world_yaw_deg,
                "degrees: the mocap system's world turned about the studio's vertical (egocap register-mocap finds it)")
      ->capture_default_str();
  static std::vector<double> mocap_shift;
  c->add_option("--mocap-world-shift", mocap_shift, "metres X,Y,Z: the mocap world's origin in the studio")
      ->delimiter(',')
      ->expected(3);
  c->add_option("--mocap-units", mocap_units, "BVH units written")
      ->check(CLI::IsMember({"mm", "cm", "m"}))
      ->capture_default_str();
  c->add_option("--subjects", opt.subjects, "number of subjects (one capture sequence each)")->capture_default_str();
  c->add_flag("--video", opt.video, "write mp4 videos (cv::VideoWriter) instead of PNG sequences");
  c->add_option("--body", opt.body,
                "body of the capture sequences' fisheye views, alpha/garment truth and label visibility: gaussians "
                "(the tracker's own) or surface (solid capsules and ellipsoids, textured, not the tracker's)")
      ->check(CLI::IsMember({"gaussians", "surface"}))
      ->capture_default_str();
  c->add_option("--threads", opt.num_threads, "renderer threads (0: all cores)")->capture_default_str();
  static std::vector<std::string> sequences;
  c->add_option("--sequences", sequences,
                "only these kinds of sequence, comma-separated: capture, fisheye_calibration, hand_eye, "
                "studio_calibration (default: all)")
      ->delimiter(',');
  c->callback([] {
    opt.out_dir = out;
    static const std::regex res_re(R"((\d+)[xX](\d+))");
    std::smatch m;
    if (!std::regex_match(resolution, m, res_re))
      throw egocap::InputError("--resolution: expected WxH, e.g. 1280x1024, got '" + resolution + "'");
    opt.width = std::stoi(m[1]);
    opt.height = std::stoi(m[2]);
    opt.mocap.noise_sigma_m = mocap_noise;
    opt.mocap.frame_rate_hz = mocap_rate;
    opt.mocap.mocap_offset_s = mocap_offset;
    opt.mocap.units_name = mocap_units;
    if (!mocap_shift.empty()) opt.mocap.world_shift_m = egocap::Vec3(mocap_shift[0], mocap_shift[1], mocap_shift[2]);
    opt.mocap.metres_per_unit = mocap_units == "mm" ? 0.001 : mocap_units == "cm" ? 0.01 : 1.0;
    opt.quiet = egocap::cli::quiet();
    opt.sequences = std::set<std::string>(sequences.begin(), sequences.end());
    const fs::path mp(motion);
    if (mp.extension() == ".bvh" || mp.extension() == ".BVH") {
      if (!fs::exists(mp)) throw egocap::InputError(motion + ": --motion file does not exist");
      if (opt.subjects != 1) throw egocap::InputError("--subjects: a BVH motion drives one subject only");
      const auto body = egocap::synth::subject_body(opt.seed, 0);
      opt.custom_motion = motion_from_bvh(mp, bvh_mapping, bvh_units, bvh_axes, body,
                                          (opt.frames - 1) / opt.frame_rate_hz, opt.frame_rate_hz);
      opt.custom_motion_name = mp.stem().string();
      static const std::regex bad(R"([^A-Za-z0-9_\-])");
      opt.custom_motion_name = std::regex_replace(opt.custom_motion_name, bad, "_");
    } else {
      opt.motion = motion;
    }
    const auto s = egocap::synth::synthesize_session(opt);
    std::cout << fmt::format("synth: {} sequences, {} images in {:.1f} s -> {}\n", s.sequences, s.images_written,
                             s.seconds, s.session_json.string());
  });
}

}  // namespace

EGOCAP_REGISTER_COMMANDS(20, register_synth);
