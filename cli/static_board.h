#pragma once
// Wiring: capture's board detector (capture/board_views.h) as validate's
// source of the static views' board corners (validate/validate.h
// StaticBoardSource), for `validate --static-images` and `qc roc --static-images`.

#include "validate/validate.h"

namespace egocap::cli {

validate::StaticBoardSource static_board_source();

}  // namespace egocap::cli
