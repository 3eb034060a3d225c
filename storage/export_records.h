#pragma once
// What every exporter writes for one labelled image: its 2D labels together
// with the 3D joints behind them, the rig pose and the camera model that maps
// the one onto the other (issue 26). Read from the store only: 2D labels
// (Label2dReader), mocap joints (MocapJointRow, world frame), rig poses
// (RigPoseRow) and the fisheye cameras' models and rig_from_camera.
//
// Frames (metres; a_from_b maps b's points into a):
//   camera  OpenCV's camera frame of the record's camera (x right, y down,
//           z forward) — for a mirrored record, the mirrored camera's (below);
//   head    the rig's frame ("head frame": the rig is worn on the head):
//           x_in_head = rig_from_camera · x_in_camera;
//   world   the studio: x_in_world = world_from_rig · x_in_head.
// For an original record: joints_in_camera = (world_from_rig ·
// rig_from_camera)⁻¹ · joints_in_world, exactly annotate's chain
// (annotate/labels.h), so projecting them through the camera's model gives
// the stored 2D labels of every labelled joint.
//
// Mirrored records (label_flags::kMirrored): the image of camera `from`
// flipped horizontally (u' = W − 1 − u, W its width) and used as if it were
// camera `to`'s, labels swapped by kLabelFlip. Such an image is the view of
// a mirrored camera and a mirrored body:
//   joint l of the record = M · (joint kLabelFlip[l] in `from`'s frame),
//   M = diag(−1, 1, 1) (the camera frame's x negated);
//   the mirrored camera's model maps M·X to (W − 1 − u, v) when `from`'s maps
//   X to (u, v): mirror_camera_model() below.
// Their head frame places the mirrored camera where the labels' camera `to`
// sits on the rig (rig_from_camera of `to`): the mirrored body is what `to`
// would see; it is not the studio's body, and world_from_rig (the frame's rig
// pose) is given for reference only.
//
// 3D context: a record has joints when its frame has mocap joints (one
// source: annotate's, "mocap:<file>", the labels' own; without one the first
// by name — the tracker's "tracker" joints are not the labels'), a rig pose with a
// transform (status not "missing") and its image camera a rig_from_camera;
// otherwise has_joints is false (its 2D labels are then all visibility 0 as
// annotate writes them, or come from a run whose mocap is gone).
//
// Threading and lifetime: as Label2dReader (borrows the Store, one thread).

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/camera.h"
#include "core/geometry.h"
#include "core/skeleton.h"
#include "storage/store.h"

namespace cv {
class Mat;
}

namespace egocap::storage {

/// The model of the horizontally flipped image of `model` (W = its width):
/// it projects M·X (M = diag(−1, 1, 1)) to (W − 1 − u, v) where `model`
/// projects X to (u, v), and unprojects likewise. OCamCalib: centre column
/// yc' = W − 1 − yc, affine d' = −d, e' = −e, polynomials and valid field of
/// view unchanged, image circle centre u' = W − 1 − u. Pinhole: cx' = W − 1 −
/// cx, tangential p2' = −p2. Applying it twice gives the model back.
CameraModel mirror_camera_model(const CameraModel& model);

/// The camera of an exported record (see the header's frames).
struct ExportCamera {
  int index = 0;                ///< 0-based position in the export's camera list (ExportRecordReader::cameras)
  std::string name;             ///< the camera's name; "<camera>_mirrored_from_<image_camera>" when mirrored
  std::string camera;           ///< the camera the labels are for (the detector they train)
  std::string image_camera;     ///< the camera whose image holds the pixels
  bool mirrored = false;
  /// Maps joints_in_camera to the 2D labels. Empty when the store's model
  /// JSON does not parse (then the record has no joints; `model_json` is the
  /// stored JSON as is).
  std::optional<CameraModel> model;
  nlohmann::json model_json;    ///< camera_model_to_json(*model), or the stored JSON
  std::optional<Rigid3> rig_from_camera;  ///< the camera in the head frame; empty without hand-eye
  /// {"id": index + 1, "name", "camera", "image_camera", "mirrored", "model":
  /// model_json (schemas/camera-model.schema.json), "rig_from_camera" (rigid
  /// JSON or null)}.
  nlohmann::json to_json() const;
};

/// One labelled image with its 3D context.
struct ExportRecord {
  LabeledImage image;           ///< the 2D labels as the store holds them (image.first: the context)
  bool mirrored = false;
  const ExportCamera* camera = nullptr;  ///< owned by the reader; valid while it lives
  std::string session_root;     ///< the session folder (image paths are relative to it)
  /// Dense 2D labels in label order: uv (OpenCV pixels; NaN when not labelled), visibility 0/1/2.
  std::array<Vec2, kNumLabels> uv_px;
  std::array<int, kNumLabels> visibility{};
  std::optional<Rigid3> world_from_rig;  ///< the frame's rig pose (empty: none, or status missing)
  std::string rig_pose_status;  ///< RigPoseStatus as text; "none" without a row
  bool has_joints = false;      ///< joints below are meaningful
  std::array<Vec3, kNumLabels> joints_in_camera_m;
  std::array<Vec3, kNumLabels> joints_in_head_m;
  std::string joints_source;    ///< MocapJointRow::source the joints came from

  std::filesystem::path image_file() const { return std::filesystem::path(session_root) / image.first.image_path; }
};

/// Streams ExportRecords in the order of Label2dReader (session, sequence,
/// frame, camera, image camera), with images whose status is not ok left out
/// (counted in skipped()). Per frame the rig pose and mocap joints are read
/// once (consecutive records share a frame).
class ExportRecordReader {
 public:
  ExportRecordReader(const Store& store, const Label2dQuery& query);
  bool next(ExportRecord& out);
  int64_t skipped() const { return skipped_; }
  /// Every camera any record so far referred to, in index order.
  const std::vector<std::unique_ptr<ExportCamera>>& cameras() const { return cameras_; }

 private:
  const ExportCamera& camera_for(CameraId camera, CameraId image_camera);
  const Store& store_;
  Label2dQuery query_;
  Label2dReader reader_;
  std::map<std::string, std::string> roots_;                        // session name -> root
  std::map<std::pair<int64_t, int64_t>, const ExportCamera*> by_key_;  // (camera, image camera)
  std::vector<std::unique_ptr<ExportCamera>> cameras_;
  int64_t frame_ = -1;
  std::optional<RigPoseRow> pose_;
  std::vector<MocapJointRow> joints_;
  int64_t skipped_ = 0;
};

/// A body matte: BGR 8-bit image in, CV_32F alpha in [0, 1] out, same size
/// (the CLI wires augment's chroma keyer; storage does not key images).
using ImageMatte = std::function<cv::Mat(const cv::Mat& bgr8)>;

/// The record's body mask: CV_8U, 1 where the matte's alpha >= 0.5, at the
/// image's size; flipped for a mirrored record. InputError when the image
/// does not decode.
cv::Mat body_mask(const ExportRecord& record, const ImageMatte& matte);
/// The same from the record's image already decoded (`image`: the image
/// camera's file as read, not flipped); `where` names it in errors.
cv::Mat body_mask(const cv::Mat& image, bool mirrored, const ImageMatte& matte, const std::string& where);

/// The subject split's short name used by YOLO-style folders: "train" / "val".
std::string short_split_name(Split split);

}  // namespace egocap::storage
