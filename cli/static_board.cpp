#include "cli/static_board.h"

#include <memory>

#include "capture/board_views.h"

namespace egocap::cli {

validate::StaticBoardSource static_board_source() {
  return [](const storage::Store& store, storage::SequenceId sequence) -> validate::StaticBoardViews {
    auto observer = std::make_shared<capture::StaticBoardObserver>(
        capture::StaticBoardObserver::for_stored_sequence(store, sequence));
    return [observer](int64_t frame, const Rigid3& world_from_rig) {
      std::vector<validate::StaticBoardView> out;
      for (auto& c : observer->observe(static_cast<int>(frame), world_from_rig))
        out.push_back({c.view.name, c.view.camera, c.view.cam_from_world, std::move(c.points_in_rig), std::move(c.uv_px)});
      return out;
    };
  };
}

}  // namespace egocap::cli
