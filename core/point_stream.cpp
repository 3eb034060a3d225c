#include "core/point_stream.h"

#include <sstream>
#include <vector>

#include <fmt/format.h>

#include "core/error.h"

namespace egocap {
namespace {

template <typename Fn>
PointStreamStats transform_lines(std::istream& in, std::ostream& out, const std::string& source, size_t arity,
                                 const char* expected, Fn&& fn) {
  PointStreamStats stats;
  std::string line;
  for (int line_no = 1; std::getline(in, line); ++line_no) {
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') {
      out << line << '\n';
      continue;
    }
    std::istringstream words(line);
    std::vector<double> values;
    std::string word;
    while (words >> word) {
      try {
        size_t used = 0;
        values.push_back(std::stod(word, &used));
        if (used != word.size()) throw std::invalid_argument(word);
      } catch (const std::exception&) {
        throw_input_error(source, "line {}: '{}' is not a number (expected {})", line_no, word, expected);
      }
    }
    if (values.size() != arity)
      throw_input_error(source, "line {}: expected {} ({} numbers), got {}", line_no, expected, arity, values.size());
    ++stats.points;
    if (!fn(values, out)) ++stats.invalid;
  }
  return stats;
}

}  // namespace

PointStreamStats project_point_stream(const CameraModel& cam, std::istream& in, std::ostream& out,
                                      const std::string& source) {
  return transform_lines(in, out, source, 3, "X Y Z", [&](const std::vector<double>& v, std::ostream& o) {
    const auto uv = project(cam, Vec3(v[0], v[1], v[2]));
    if (!uv) {
      o << "nan nan\n";
      return false;
    }
    o << fmt::format("{:.9f} {:.9f}\n", uv->x(), uv->y());
    return true;
  });
}

PointStreamStats unproject_pixel_stream(const CameraModel& cam, std::istream& in, std::ostream& out,
                                        const std::string& source) {
  return transform_lines(in, out, source, 2, "u v", [&](const std::vector<double>& v, std::ostream& o) {
    const auto ray = unproject(cam, Vec2(v[0], v[1]));
    if (!ray) {
      o << "nan nan nan\n";
      return false;
    }
    o << fmt::format("{:.12f} {:.12f} {:.12f}\n", ray->x(), ray->y(), ray->z());
    return true;
  });
}

}  // namespace egocap
