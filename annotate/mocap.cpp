#include "annotate/mocap.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "core/error.h"
#include "core/text.h"

namespace egocap::annotate {
namespace {

std::string trim(std::string_view s) {
  size_t a = 0, b = s.size();
  while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
  while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
  std::string out(s.substr(a, b - a));
  if (out.size() >= 2 && out.front() == '"' && out.back() == '"') out = out.substr(1, out.size() - 2);
  return out;
}

std::vector<std::string> split(std::string_view line, char sep) {
  std::vector<std::string> out;
  size_t start = 0;
  while (true) {
    const size_t p = line.find(sep, start);
    out.push_back(trim(line.substr(start, p == std::string_view::npos ? std::string_view::npos : p - start)));
    if (p == std::string_view::npos) break;
    start = p + 1;
  }
  return out;
}

bool parse_double(const std::string& s, double* out) {
  std::string_view v(s);
  if (!v.empty() && v.front() == '+') v.remove_prefix(1);
  auto [ptr, ec] = std::from_chars(v.data(), v.data() + v.size(), *out);
  return ec == std::errc() && ptr == v.data() + v.size() && std::isfinite(*out);
}

}  // namespace

PositionClip parse_position_csv(const std::string& text, const std::string& source, const CsvReadOptions& options) {
  const double scale = metres_per_unit_from_string(options.units, source);
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  std::vector<std::string> header;
  char sep = ',';
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (trim(line).empty() || trim(line)[0] == '#') continue;
    if (line.find(',') != std::string::npos)
      sep = ',';
    else if (line.find(';') != std::string::npos)
      sep = ';';
    else
      sep = '\t';
    header = split(line, sep);
    break;
  }
  if (header.empty()) throw_input_error(source, "empty CSV (expected a header row)");
  int time_col = -1;
  bool frame_col = false;
  struct Axis {
    int joint, axis;
  };
  std::map<int, Axis> columns;
  PositionClip clip;
  clip.source = source;
  std::map<std::string, int> joint_index;
  std::vector<std::array<int, 3>> joint_cols;
  for (size_t c = 0; c < header.size(); ++c) {
    const std::string h = ascii_lower(header[c]);
    if (h == "time" || h == "time_s" || h == "t" || h == "timestamp" || h == "time (s)") {
      time_col = static_cast<int>(c);
      continue;
    }
    if (h == "frame" && time_col < 0) {
      time_col = static_cast<int>(c);
      frame_col = true;
      continue;
    }
    if (header[c].size() >= 3) {
      const char s = header[c][header[c].size() - 2];
      const char a = static_cast<char>(std::tolower(static_cast<unsigned char>(header[c].back())));
      if ((s == '_' || s == '.' || s == ':' || s == ' ') && (a == 'x' || a == 'y' || a == 'z')) {
        const std::string name = header[c].substr(0, header[c].size() - 2);
        auto it = joint_index.find(name);
        if (it == joint_index.end()) {
          it = joint_index.emplace(name, static_cast<int>(clip.names.size())).first;
          clip.names.push_back(name);
          joint_cols.push_back({-1, -1, -1});
        }
        int& slot = joint_cols[it->second][a - 'x'];
        if (slot >= 0) throw_input_error(source, "line {}: column '{}' appears twice", line_no, header[c]);
        slot = static_cast<int>(c);
        continue;
      }
    }
    if (!h.empty())
      throw_input_error(source,
                        "line {}: column '{}' is neither a time column (time, time_s, t, timestamp, frame) nor a "
                        "joint coordinate (<joint>_x, _y, _z)",
                        line_no, header[c]);
  }
  if (time_col < 0) throw_input_error(source, "line {}: no time column (time, time_s, t, timestamp or frame)", line_no);
  if (frame_col && !(options.frame_rate_hz > 0))
    throw_input_error(source, "line {}: the time column is 'frame': give the frame rate (Hz)", line_no);
  if (clip.names.empty()) throw_input_error(source, "line {}: no joint columns (<joint>_x, <joint>_y, <joint>_z)", line_no);
  for (size_t j = 0; j < clip.names.size(); ++j)
    for (int a = 0; a < 3; ++a)
      if (joint_cols[j][a] < 0)
        throw_input_error(source, "line {}: joint '{}' lacks its {} column", line_no, clip.names[j],
                          std::string(1, static_cast<char>('x' + a)));
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (trim(line).empty() || trim(line)[0] == '#') continue;
    const auto cells = split(line, sep);
    if (cells.size() != header.size())
      throw_input_error(source, "line {}: {} cells, expected {} (as in the header)", line_no, cells.size(),
                        header.size());
    double t = 0;
    if (!parse_double(cells[time_col], &t))
      throw_input_error(source, "line {}: bad time '{}'", line_no, cells[time_col]);
    if (frame_col) t /= options.frame_rate_hz;
    if (!clip.times_s.empty() && !(t > clip.times_s.back()))
      throw_input_error(source, "line {}: time {} is not after the previous sample's {}", line_no, t,
                        clip.times_s.back());
    clip.times_s.push_back(t);
    for (size_t j = 0; j < clip.names.size(); ++j) {
      Vec3 p;
      for (int a = 0; a < 3; ++a) {
        const std::string& cell = cells[joint_cols[j][a]];
        if (!parse_double(cell, &p[a]))
          throw_input_error(source, "line {}: joint '{}' {}: bad number '{}'", line_no, clip.names[j],
                            std::string(1, static_cast<char>('x' + a)), cell);
      }
      clip.positions_m.push_back(p * scale);
    }
  }
  if (clip.times_s.empty()) throw_input_error(source, "no data rows after the header");
  return clip;
}

PositionClip read_position_csv(const std::filesystem::path& path, const CsvReadOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw_input_error(path.string(), "cannot open CSV file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_position_csv(ss.str(), path.string(), options);
}

MocapClip::MocapClip(Bvh bvh) : data_(std::move(bvh)) {
  const Bvh& b = std::get<Bvh>(data_);
  for (const auto& j : b.joints) {
    names_.push_back(j.name);
    parents_.push_back(j.parent);
  }
}

MocapClip::MocapClip(PositionClip clip) : data_(std::move(clip)) {
  const PositionClip& c = std::get<PositionClip>(data_);
  names_ = c.names;
  parents_.assign(names_.size(), -1);
}

const std::string& MocapClip::source() const {
  return std::visit([](const auto& d) -> const std::string& { return d.source; }, data_);
}

int MocapClip::find(const std::string& name) const {
  for (size_t i = 0; i < names_.size(); ++i)
    if (names_[i] == name) return static_cast<int>(i);
  return -1;
}

double MocapClip::start_s() const {
  if (const auto* c = std::get_if<PositionClip>(&data_)) return c->times_s.front();
  return 0.0;
}

double MocapClip::end_s() const {
  if (const auto* c = std::get_if<PositionClip>(&data_)) return c->times_s.back();
  return std::get<Bvh>(data_).duration_s();
}

int MocapClip::num_samples() const {
  if (const auto* c = std::get_if<PositionClip>(&data_)) return static_cast<int>(c->times_s.size());
  return std::get<Bvh>(data_).num_frames;
}

double MocapClip::sample_time_s(int i) const {
  if (i < 0 || i >= num_samples()) throw_input_error(source(), "sample {} out of range ({} samples)", i, num_samples());
  if (const auto* c = std::get_if<PositionClip>(&data_)) return c->times_s[static_cast<size_t>(i)];
  return i * std::get<Bvh>(data_).frame_time_s;
}

double MocapClip::sample_interval_s() const {
  if (const auto* b = std::get_if<Bvh>(&data_)) return b->frame_time_s;
  const int n = num_samples();
  return n > 1 ? (end_s() - start_s()) / (n - 1) : 0.0;
}

std::vector<Rigid3> MocapClip::sample_index(int i) const {
  if (const auto* b = std::get_if<Bvh>(&data_)) return bvh_forward_kinematics(*b, i);
  const auto& c = std::get<PositionClip>(data_);
  if (i < 0 || i >= static_cast<int>(c.times_s.size()))
    throw_input_error(c.source, "sample {} out of range ({} samples)", i, c.times_s.size());
  std::vector<Rigid3> out(c.names.size());
  for (size_t j = 0; j < c.names.size(); ++j) out[j].translation = c.positions_m[i * c.names.size() + j];
  return out;
}

std::vector<Rigid3> MocapClip::sample(double t_s) const {
  if (const auto* b = std::get_if<Bvh>(&data_)) return bvh_forward_kinematics_at(*b, t_s);
  const auto& c = std::get<PositionClip>(data_);
  const double eps = 1e-9;
  if (!(t_s >= c.times_s.front() - eps && t_s <= c.times_s.back() + eps))
    throw_input_error(c.source, "time {:.6f} s outside the clip [{:.6f}, {:.6f}] s", t_s, c.times_s.front(),
                      c.times_s.back());
  const size_t n = c.names.size();
  auto it = std::upper_bound(c.times_s.begin(), c.times_s.end(), t_s);
  size_t i1 = static_cast<size_t>(it - c.times_s.begin());
  if (i1 == 0) i1 = 1;
  if (i1 >= c.times_s.size()) i1 = c.times_s.size() - 1;
  std::vector<Rigid3> out(n);
  if (c.times_s.size() == 1) return sample_index(0);
  const size_t i0 = i1 - 1;
  const double s = std::clamp((t_s - c.times_s[i0]) / (c.times_s[i1] - c.times_s[i0]), 0.0, 1.0);
  for (size_t j = 0; j < n; ++j)
    out[j].translation = (1 - s) * c.positions_m[i0 * n + j] + s * c.positions_m[i1 * n + j];
  return out;
}

MocapClip load_mocap(const std::filesystem::path& path, const MocapReadOptions& options) {
  std::string format = ascii_lower(options.format);
  if (format == "auto") {
    const std::string ext = ascii_lower(path.extension().string());
    if (ext == ".bvh")
      format = "bvh";
    else if (ext == ".csv" || ext == ".tsv" || ext == ".txt")
      format = "csv";
    else
      throw_input_error(path.string(), "cannot tell the mocap format from the extension (give bvh or csv)");
  }
  if (format == "bvh") {
    BvhReadOptions o;
    o.units = options.units;
    o.position_policy = options.position_policy;
    return MocapClip(read_bvh(path, o));
  }
  if (format == "csv") {
    CsvReadOptions o;
    o.units = ascii_lower(options.units) == "auto" ? "m" : options.units;
    o.frame_rate_hz = options.csv_frame_rate_hz;
    return MocapClip(read_position_csv(path, o));
  }
  throw_input_error(path.string(), "unknown mocap format '{}' (expected bvh or csv)", options.format);
}

}  // namespace egocap::annotate
