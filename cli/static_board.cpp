#include "cli/static_board.h"

#include <memory>
#include <string>

#include "capture/board_views.h"
#include "core/error.h"

namespace egocap::cli {

validate::StaticBoardSource static_board_source() {
  return [](const storage::Store& store, storage::SequenceId sequence) -> validate::StaticBoardViews {
    std::shared_ptr<capture::StaticBoardObserver> observer;
    try {
      observer = std::make_shared<capture::StaticBoardObserver>(
          capture::StaticBoardObserver::for_stored_sequence(store, sequence));
    } catch (const InputError& e) {
      // The static images are read by default: say how to go on without them
      // (a session folder moved or archived since track-rig).
      throw InputError(std::string(e.what()) +
                       " (the static cameras' images are read to check every rig pose against them: give the session "
                       "folder back where the store says it is, or --no-static-images to skip that check)");
    }
    return [observer](int64_t frame, const Rigid3& world_from_rig) {
      std::vector<validate::StaticBoardView> out;
      for (auto& c : observer->observe(static_cast<int>(frame), world_from_rig))
        out.push_back({c.view.name, c.view.camera, c.view.cam_from_world, std::move(c.points_in_rig), std::move(c.uv_px)});
      return out;
    };
  };
}

}  // namespace egocap::cli
