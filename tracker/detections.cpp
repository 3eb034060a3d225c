#include "tracker/detections.h"

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "core/error.h"
#include "core/json_io.h"

namespace egocap::tracker {
namespace {

int label_index(std::string_view name) {
  for (int l = 0; l < kNumLabels; ++l)
    if (kLabelNames[static_cast<std::size_t>(l)] == name) return l;
  return -1;
}

Detection make_detection(const std::string& where, int label, double u, double v, double confidence) {
  if (!std::isfinite(u) || !std::isfinite(v) || u < -0.5 || v < -0.5)
    throw InputError(fmt::format("{}: expected a finite pixel (u, v >= -0.5), got ({}, {})", where, u, v));
  if (!(confidence >= 0.0 && confidence <= 1.0))
    throw InputError(fmt::format("{}: confidence must be in [0, 1], got {}", where, confidence));
  return Detection{static_cast<Label>(label), Vec2(u, v), confidence};
}

void add(DetectionSet& set, const std::string& where, int frame, const std::string& camera, const Detection& d) {
  auto& list = set.frames[frame][camera];
  for (const Detection& e : list)
    if (e.label == d.label)
      throw InputError(fmt::format("{}: a second detection of {} in frame {}, camera {}", where, label_name(d.label),
                                   frame, camera));
  list.push_back(d);
}

DetectionSet read_json(const std::filesystem::path& path) {
  const nlohmann::json j = read_json_file(path);
  validate_json(j, "detections", path.string());
  const auto& labels = j.at("labels");
  if (labels.size() != static_cast<std::size_t>(kNumLabels))
    throw InputError(fmt::format("{}: field /labels: expected the {} EgoCap labels, got {} entries", path.string(),
                                 kNumLabels, labels.size()));
  for (int l = 0; l < kNumLabels; ++l)
    if (labels[static_cast<std::size_t>(l)].get<std::string>() != kLabelNames[static_cast<std::size_t>(l)])
      throw InputError(fmt::format("{}: field /labels/{}: expected '{}' (the labels in EgoCap's order), got '{}'",
                                   path.string(), l, kLabelNames[static_cast<std::size_t>(l)],
                                   labels[static_cast<std::size_t>(l)].get<std::string>()));
  DetectionSet set;
  std::set<int> seen;
  for (std::size_t f = 0; f < j.at("frames").size(); ++f) {
    const auto& fr = j.at("frames")[f];
    const int frame = fr.at("frame").get<int>();
    if (!seen.insert(frame).second)
      throw InputError(fmt::format("{}: field /frames/{}: frame {} is listed twice", path.string(), f, frame));
    for (const auto& [camera, entries] : fr.at("views").items()) {
      const std::string where = fmt::format("{}: frame {}, camera {}", path.string(), frame, camera);
      if (entries.size() != static_cast<std::size_t>(kNumLabels))
        throw InputError(fmt::format("{}: expected {} [u, v, confidence] entries (one per label), got {}", where,
                                     kNumLabels, entries.size()));
      set.frames[frame][camera];  // a view with no detection still counts as listed
      for (int l = 0; l < kNumLabels; ++l) {
        const auto& e = entries[static_cast<std::size_t>(l)];
        const Detection d = make_detection(where + ", " + std::string(kLabelNames[static_cast<std::size_t>(l)]), l,
                                           e[0].get<double>(), e[1].get<double>(), e[2].get<double>());
        if (d.confidence > 0.0) add(set, path.string(), frame, camera, d);
      }
    }
  }
  return set;
}

DetectionSet read_csv(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw InputError(fmt::format("{}: cannot open the detection file", path.string()));
  std::string line;
  if (!std::getline(in, line))
    throw InputError(fmt::format("{}: empty; expected the header frame,camera,label,u,v,confidence", path.string()));
  if (!line.empty() && line.back() == '\r') line.pop_back();
  if (line != "frame,camera,label,u,v,confidence")
    throw InputError(fmt::format("{}: line 1: expected the header 'frame,camera,label,u,v,confidence', got '{}'",
                                 path.string(), line));
  DetectionSet set;
  int row = 1;
  while (std::getline(in, line)) {
    ++row;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    const std::string where = fmt::format("{}: line {}", path.string(), row);
    if (cells.size() != 6) throw InputError(fmt::format("{}: expected 6 comma-separated fields, got {}", where, cells.size()));
    const auto number = [&](const std::string& text, const char* field) {
      std::size_t used = 0;
      double v = 0;
      try {
        v = std::stod(text, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used == 0 || used != text.size())
        throw InputError(fmt::format("{}: field {}: expected a number, got '{}'", where, field, text));
      return v;
    };
    const double frame_value = number(cells[0], "frame");
    if (frame_value != std::floor(frame_value) || frame_value < 0 || frame_value > 1e9)
      throw InputError(fmt::format("{}: field frame: expected a frame index >= 0, got '{}'", where, cells[0]));
    const int label = label_index(cells[2]);
    if (label < 0) throw InputError(fmt::format("{}: field label: unknown label '{}' (expected one of EgoCap's 18)", where, cells[2]));
    if (cells[1].empty()) throw InputError(fmt::format("{}: field camera: empty", where));
    const Detection d = make_detection(where, label, number(cells[3], "u"), number(cells[4], "v"), number(cells[5], "confidence"));
    if (d.confidence > 0.0) add(set, where, static_cast<int>(frame_value), cells[1], d);
  }
  return set;
}

}  // namespace

std::vector<std::vector<Detection>> DetectionSet::for_frame(int frame, const std::vector<std::string>& cameras) const {
  std::vector<std::vector<Detection>> out(cameras.size());
  const auto it = frames.find(frame);
  if (it == frames.end()) return out;
  for (std::size_t c = 0; c < cameras.size(); ++c)
    if (auto v = it->second.find(cameras[c]); v != it->second.end()) out[c] = v->second;
  return out;
}

DetectionSet read_detections(const std::filesystem::path& path) {
  const std::string ext = path.extension().string();
  if (ext == ".json") return read_json(path);
  if (ext == ".csv") return read_csv(path);
  throw InputError(fmt::format("{}: expected a .json or .csv detection file", path.string()));
}

void check_detections(const DetectionSet& set, const std::filesystem::path& path, int num_frames,
                      const std::vector<std::string>& cameras) {
  for (const auto& [frame, views] : set.frames) {
    if (frame < 0 || frame >= num_frames)
      throw InputError(fmt::format("{}: frame {} is outside the sequence (frames 0..{})", path.string(), frame,
                                   num_frames - 1));
    for (const auto& [camera, list] : views)
      if (std::find(cameras.begin(), cameras.end(), camera) == cameras.end())
        throw InputError(fmt::format("{}: frame {}: camera '{}' is not one of the sequence's fisheye cameras ({})",
                                     path.string(), frame, camera, fmt::join(cameras, ", ")));
  }
}

}  // namespace egocap::tracker
