// The store's vocabulary: one word per enumerator (storage/vocabulary.h).

#include "storage/vocabulary.h"

#include <array>
#include <stdexcept>

#include "core/error.h"

namespace egocap::storage {

namespace {

template <typename E, size_t N>
std::string enum_to_string(E v, const std::array<const char*, N>& names) {
  const auto i = static_cast<size_t>(v);
  if (i >= N) throw std::invalid_argument("storage: enum value out of range");
  return names[i];
}

template <typename E, size_t N>
E enum_from_string(const std::string& s, const std::array<const char*, N>& names, const std::string& where) {
  for (size_t i = 0; i < N; ++i)
    if (s == names[i]) return static_cast<E>(i);
  std::string list;
  for (size_t i = 0; i < N; ++i) list += std::string(i ? ", " : "") + "'" + names[i] + "'";
  throw_input_error(where, "expected one of {}, got '{}'", list, s);
}

constexpr std::array<const char*, 2> kSplitNames = {"train", "validation"};
constexpr std::array<const char*, 2> kCameraKindNames = {"static", "fisheye"};
constexpr std::array<const char*, 4> kSequenceKindNames = {"capture", "fisheye_calibration", "hand_eye",
                                                           "studio_calibration"};
constexpr std::array<const char*, 3> kImageStatusNames = {"ok", "missing", "unreadable"};
constexpr std::array<const char*, 4> kRigPoseStatusNames = {"ok", "single_view", "interpolated", "missing"};
constexpr std::array<const char*, 3> kJobStatusNames = {"running", "done", "failed"};

}  // namespace

std::string to_string(Split v) { return enum_to_string(v, kSplitNames); }
std::string to_string(CameraKind v) { return enum_to_string(v, kCameraKindNames); }
std::string to_string(SequenceKind v) { return enum_to_string(v, kSequenceKindNames); }
std::string to_string(ImageStatus v) { return enum_to_string(v, kImageStatusNames); }
std::string to_string(RigPoseStatus v) { return enum_to_string(v, kRigPoseStatusNames); }
std::string to_string(JobStatus v) { return enum_to_string(v, kJobStatusNames); }
Split split_from_string(const std::string& s, const std::string& where) {
  return enum_from_string<Split>(s, kSplitNames, where);
}
CameraKind camera_kind_from_string(const std::string& s, const std::string& where) {
  return enum_from_string<CameraKind>(s, kCameraKindNames, where);
}
SequenceKind sequence_kind_from_string(const std::string& s, const std::string& where) {
  return enum_from_string<SequenceKind>(s, kSequenceKindNames, where);
}
ImageStatus image_status_from_string(const std::string& s, const std::string& where) {
  return enum_from_string<ImageStatus>(s, kImageStatusNames, where);
}
RigPoseStatus rig_pose_status_from_string(const std::string& s, const std::string& where) {
  return enum_from_string<RigPoseStatus>(s, kRigPoseStatusNames, where);
}
JobStatus job_status_from_string(const std::string& s, const std::string& where) {
  return enum_from_string<JobStatus>(s, kJobStatusNames, where);
}

}  // namespace egocap::storage
