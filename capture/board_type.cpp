#include "capture/board_type.h"

#include <array>
#include <stdexcept>

namespace egocap::capture {

std::span<const BoardTypeInfo* const> board_types() {
  static const std::array<const BoardTypeInfo*, 2> types = {&aprilgrid_type_info(), &checkerboard_type_info()};
  return types;
}

const BoardTypeInfo& board_type_info(BoardType type) {
  for (const BoardTypeInfo* t : board_types())
    if (t->type == type) return *t;
  throw std::logic_error("board_type_info: a BoardType without an entry in board_types()");
}

const BoardTypeInfo* find_board_type(std::string_view name) {
  for (const BoardTypeInfo* t : board_types())
    if (t->name == name) return t;
  return nullptr;
}

std::string board_type_names() {
  std::string out;
  const auto types = board_types();
  for (size_t i = 0; i < types.size(); ++i)
    out += std::string(i == 0 ? "" : i + 1 == types.size() ? " or " : ", ") + std::string(types[i]->name);
  return out;
}

}  // namespace egocap::capture
