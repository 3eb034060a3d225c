#pragma once
// An AprilTag 3 tag family by name, owned for the scope of its user (the
// library's create/destroy pair). The board layout (capture/aprilgrid_board.cpp)
// and the AprilGrid detector (capture/aprilgrid_detector.cpp) both need one.

#include <string>

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h11.h>

#include "core/error.h"

namespace egocap::capture {

class AprilTagFamily {
 public:
  /// InputError "<where>: field /family: unsupported tag family ..." for a name
  /// the project does not read.
  AprilTagFamily(const std::string& name, const std::string& where) {
    if (name == "tag36h11") family_ = tag36h11_create(), destroy_ = tag36h11_destroy;
    else if (name == "tag25h9") family_ = tag25h9_create(), destroy_ = tag25h9_destroy;
    else if (name == "tag16h5") family_ = tag16h5_create(), destroy_ = tag16h5_destroy;
    else
      throw_input_error(where, "field /family: unsupported tag family '{}' (expected tag36h11, tag25h9 or tag16h5)",
                        name);
  }
  ~AprilTagFamily() { destroy_(family_); }
  AprilTagFamily(const AprilTagFamily&) = delete;
  AprilTagFamily& operator=(const AprilTagFamily&) = delete;

  apriltag_family_t* get() const { return family_; }
  const apriltag_family_t* operator->() const { return family_; }

 private:
  apriltag_family_t* family_ = nullptr;
  void (*destroy_)(apriltag_family_t*) = nullptr;
};

}  // namespace egocap::capture
