#include "capture/session.h"

#include <cctype>
#include <cstdio>
#include <set>

#include "core/error.h"
#include "core/frame_source.h"
#include "core/json_io.h"

namespace egocap::capture {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Checks that a printf pattern has exactly one integer conversion (%d, %06d, ...)
// and no other conversions, so formatting it with an int is safe.
void check_pattern(const std::string& pattern, const std::string& where) {
  int conversions = 0;
  for (size_t i = 0; i < pattern.size(); ++i) {
    if (pattern[i] != '%') continue;
    if (i + 1 < pattern.size() && pattern[i + 1] == '%') {
      ++i;
      continue;
    }
    size_t j = i + 1;
    while (j < pattern.size() && (std::isdigit(static_cast<unsigned char>(pattern[j])) || pattern[j] == '0'))
      ++j;
    if (j >= pattern.size() || (pattern[j] != 'd' && pattern[j] != 'i' && pattern[j] != 'u'))
      throw_input_error(where, "image pattern '{}' has a conversion other than %d (expected e.g. %06d)",
                        pattern);
    ++conversions;
    i = j;
  }
  if (conversions != 1)
    throw_input_error(where, "image pattern '{}' must contain exactly one %d-style frame number, has {}",
                      pattern, conversions);
}

fs::path resolve(const fs::path& root, const std::string& rel) {
  const fs::path p(rel);
  return p.is_absolute() ? p : (root / p).lexically_normal();
}

fs::path require_file(const fs::path& root, const json& j, const std::string& where,
                      const std::string& field) {
  const fs::path p = resolve(root, j.get<std::string>());
  // The error_code form: a name the file system refuses (a component longer
  // than 255 bytes, found by fuzz_session) is the manifest's fault, not a throw
  // of std::filesystem_error.
  std::error_code ec;
  if (!fs::is_regular_file(p, ec))
    throw_input_error(where, "field {}: file '{}' {}", field, p.string(),
                      ec && ec != std::errc::no_such_file_or_directory ? "cannot be opened: " + ec.message()
                                                                       : std::string("does not exist"));
  return p;
}

std::string relative_to(const fs::path& p, const fs::path& root) {
  if (p.is_relative() || root.empty()) return p.generic_string();
  const fs::path rel = p.lexically_relative(root);
  if (rel.empty() || *rel.begin() == "..") return p.generic_string();
  return rel.generic_string();
}

ViewSource view_from_json(const json& j, const fs::path& root, const std::string& where,
                          const std::string& field) {
  ViewSource v;
  v.first_index = j.value("first_index", 0);
  if (j.contains("images")) {
    const std::string pat = j.at("images").get<std::string>();
    check_pattern(pat, where + ": field " + field + "/images");
    v.images = resolve(root, pat);
  } else {
    v.video = require_file(root, j.at("video"), where, field + "/video");
  }
  return v;
}

json view_to_json(const ViewSource& v, const fs::path& root) {
  json j = json::object();
  if (v.images) j["images"] = relative_to(*v.images, root);
  if (v.video) j["video"] = relative_to(*v.video, root);
  if (v.first_index != 0) j["first_index"] = v.first_index;
  return j;
}

}  // namespace

fs::path ViewSource::frame_path(int frame) const {
  if (!images) throw InputError("frame_path: view is a video, not an image sequence");
  return FrameSource::image_sequence(*images, first_index).path_of(frame);
}

const SessionSequence* Session::find_sequence(const std::string& n) const {
  for (const auto& s : sequences)
    if (s.name == n) return &s;
  return nullptr;
}
const SessionStaticCamera* Session::find_static_camera(const std::string& n) const {
  for (const auto& c : static_cameras)
    if (c.name == n) return &c;
  return nullptr;
}
const SessionFisheyeCamera* Session::find_fisheye_camera(const std::string& n) const {
  for (const auto& c : fisheye_cameras)
    if (c.name == n) return &c;
  return nullptr;
}

Session session_from_json(const json& j, const fs::path& root_in, const std::string& where) {
  validate_json(j, "session-manifest", where);
  const fs::path root = fs::absolute(root_in).lexically_normal();
  Session s;
  s.root = root;
  s.name = j.at("name").get<std::string>();
  s.created_by = j.value("created_by", "");

  std::set<std::string> subject_ids;
  for (size_t i = 0; i < j.at("subjects").size(); ++i) {
    const json& js = j["subjects"][i];
    SessionSubject sub{js.at("id").get<std::string>(), js.at("split").get<std::string>()};
    if (!subject_ids.insert(sub.id).second)
      throw_input_error(where, "field /subjects/{}/id: duplicate subject '{}'", i, sub.id);
    s.subjects.push_back(sub);
  }
  s.board = require_file(root, j.at("board"), where, "/board");
  if (j.contains("rig")) s.rig = require_file(root, j.at("rig"), where, "/rig");

  std::set<std::string> names;
  for (size_t i = 0; i < j.at("static_cameras").size(); ++i) {
    const json& jc = j["static_cameras"][i];
    const std::string f = fmt::format("/static_cameras/{}", i);
    SessionStaticCamera c{jc.at("name").get<std::string>(), std::nullopt};
    if (jc.contains("calibration")) c.calibration = require_file(root, jc.at("calibration"), where, f + "/calibration");
    if (!names.insert(c.name).second)
      throw_input_error(where, "field {}/name: duplicate camera name '{}'", f, c.name);
    s.static_cameras.push_back(c);
  }
  for (size_t i = 0; i < j.at("fisheye_cameras").size(); ++i) {
    const json& jc = j["fisheye_cameras"][i];
    const std::string f = fmt::format("/fisheye_cameras/{}", i);
    SessionFisheyeCamera c;
    c.name = jc.at("name").get<std::string>();
    if (jc.contains("calibration")) c.calibration = require_file(root, jc.at("calibration"), where, f + "/calibration");
    if (jc.contains("board_from_camera"))
      c.board_from_camera = require_file(root, jc.at("board_from_camera"), where, f + "/board_from_camera");
    if (jc.contains("field_of_view_deg")) c.field_of_view_deg = jc.at("field_of_view_deg").get<double>();
    if (!names.insert(c.name).second)
      throw_input_error(where, "field {}/name: duplicate camera name '{}'", f, c.name);
    s.fisheye_cameras.push_back(c);
  }

  std::set<std::string> seq_names;
  for (size_t i = 0; i < j.at("sequences").size(); ++i) {
    const json& jq = j["sequences"][i];
    const std::string f = fmt::format("/sequences/{}", i);
    SessionSequence q;
    q.name = jq.at("name").get<std::string>();
    if (!seq_names.insert(q.name).second)
      throw_input_error(where, "field {}/name: duplicate sequence name '{}'", f, q.name);
    q.subject = jq.at("subject").get<std::string>();
    if (!subject_ids.count(q.subject))
      throw_input_error(where, "field {}/subject: subject '{}' is not listed in /subjects", f, q.subject);
    q.kind = storage::sequence_kind_from_string(jq.at("kind").get<std::string>(), where + ": field " + f + "/kind");
    q.num_frames = jq.at("num_frames").get<int>();
    q.frame_rate_hz = jq.at("frame_rate_hz").get<double>();
    if (jq.contains("static_views")) {
      for (const auto& [cam, jv] : jq["static_views"].items()) {
        const std::string fv = f + "/static_views/" + cam;
        if (!s.find_static_camera(cam))
          throw_input_error(where, "field {}: camera '{}' is not listed in /static_cameras", fv, cam);
        q.static_views[cam] = view_from_json(jv, root, where, fv);
      }
    }
    if (jq.contains("fisheye_views")) {
      for (const auto& [cam, jv] : jq["fisheye_views"].items()) {
        const std::string fv = f + "/fisheye_views/" + cam;
        if (!s.find_fisheye_camera(cam))
          throw_input_error(where, "field {}: camera '{}' is not listed in /fisheye_cameras", fv, cam);
        q.fisheye_views[cam] = view_from_json(jv, root, where, fv);
      }
    }
    if (jq.contains("mocap")) {
      SessionMocap m;
      m.file = require_file(root, jq["mocap"].at("file"), where, f + "/mocap/file");
      m.format = jq["mocap"].at("format").get<std::string>();
      q.mocap = m;
    }
    if (jq.contains("calibration_board"))
      q.calibration_board = require_file(root, jq.at("calibration_board"), where, f + "/calibration_board");
    if (q.kind != storage::SequenceKind::kCapture && !q.calibration_board)
      throw_input_error(where, "field {}/calibration_board: required for a {} sequence", f, to_string(q.kind));
    s.sequences.push_back(std::move(q));
  }
  return s;
}

std::vector<std::string> session_warnings(const Session& s) {
  std::vector<std::string> out;
  for (size_t a = 0; a < s.fisheye_cameras.size(); ++a)
    for (size_t b = a + 1; b < s.fisheye_cameras.size(); ++b) {
      const auto& ca = s.fisheye_cameras[a];
      const auto& cb = s.fisheye_cameras[b];
      std::error_code ec;
      if (!ca.calibration || !cb.calibration) continue;
      if (ca.calibration->lexically_normal() == cb.calibration->lexically_normal() ||
          fs::equivalent(*ca.calibration, *cb.calibration, ec))
        out.push_back(fmt::format("fisheye cameras '{}' and '{}' name the same calibration file {} (each lens needs "
                                  "its own calibration)",
                                  ca.name, cb.name, ca.calibration->string()));
    }
  return out;
}

namespace {

std::string calibrate_studio_command(const Session& s) {
  return fmt::format("egocap calibrate studio '{}' --update-session", s.root.string());
}
std::string calibrate_fisheye_command(const Session& s, const std::string& camera) {
  return fmt::format("egocap calibrate fisheye --update-session '{}' --camera {} ...", s.root.string(), camera);
}

}  // namespace

const fs::path& require_calibration(const Session& s, const SessionStaticCamera& c) {
  if (!c.calibration)
    throw_input_error((s.root / "session.json").string(),
                      "static camera '{}' has no calibration (field calibration); `{}` writes it", c.name,
                      calibrate_studio_command(s));
  return *c.calibration;
}

const fs::path& require_calibration(const Session& s, const SessionFisheyeCamera& c) {
  if (!c.calibration)
    throw_input_error((s.root / "session.json").string(),
                      "fisheye camera '{}' has no calibration (field calibration); `{}` writes it", c.name,
                      calibrate_fisheye_command(s, c.name));
  return *c.calibration;
}

void require_calibrated(const Session& s, std::string_view stage) {
  std::vector<std::string> statics, steps;
  for (const auto& c : s.static_cameras)
    if (!c.calibration) statics.push_back(c.name);
  if (!statics.empty())
    steps.push_back(fmt::format("static camera{} {}: `{}`", statics.size() > 1 ? "s" : "", fmt::join(statics, ", "),
                                calibrate_studio_command(s)));
  for (const auto& c : s.fisheye_cameras)
    if (!c.calibration) steps.push_back(fmt::format("fisheye camera {}: `{}`", c.name, calibrate_fisheye_command(s, c.name)));
  if (!steps.empty())
    throw_input_error((s.root / "session.json").string(), "{} needs every camera calibrated; not calibrated yet: {}",
                      stage, fmt::join(steps, "; "));
}

Session read_session(const fs::path& path) {
  fs::path file = path;
  std::error_code ec;
  if (fs::is_directory(path, ec)) file = path / "session.json";
  if (!fs::is_regular_file(file, ec))
    throw_input_error(path.string(), "no session manifest (expected a folder with session.json or the file itself){}",
                      ec && ec != std::errc::no_such_file_or_directory ? ": " + ec.message() : std::string());
  const json j = read_json_file(file);
  return session_from_json(j, file.parent_path().empty() ? fs::path(".") : file.parent_path(), file.string());
}

json session_to_json(const Session& s, const fs::path& root_in) {
  const fs::path root = root_in.empty() ? fs::path() : fs::absolute(root_in).lexically_normal();
  json j;
  j["format"] = "egocap-session";
  j["version"] = 1;
  j["name"] = s.name;
  if (!s.created_by.empty()) j["created_by"] = s.created_by;
  j["subjects"] = json::array();
  for (const auto& sub : s.subjects) j["subjects"].push_back({{"id", sub.id}, {"split", sub.split}});
  j["board"] = relative_to(s.board, root);
  if (s.rig) j["rig"] = relative_to(*s.rig, root);
  j["static_cameras"] = json::array();
  for (const auto& c : s.static_cameras) {
    json jc = {{"name", c.name}};
    if (c.calibration) jc["calibration"] = relative_to(*c.calibration, root);
    j["static_cameras"].push_back(jc);
  }
  j["fisheye_cameras"] = json::array();
  for (const auto& c : s.fisheye_cameras) {
    json jc = {{"name", c.name}};
    if (c.calibration) jc["calibration"] = relative_to(*c.calibration, root);
    if (c.board_from_camera) jc["board_from_camera"] = relative_to(*c.board_from_camera, root);
    if (c.field_of_view_deg) jc["field_of_view_deg"] = *c.field_of_view_deg;
    j["fisheye_cameras"].push_back(jc);
  }
  j["sequences"] = json::array();
  for (const auto& q : s.sequences) {
    json jq = {{"name", q.name},
               {"subject", q.subject},
               {"kind", to_string(q.kind)},
               {"num_frames", q.num_frames},
               {"frame_rate_hz", q.frame_rate_hz}};
    if (!q.static_views.empty()) {
      jq["static_views"] = json::object();
      for (const auto& [cam, v] : q.static_views) jq["static_views"][cam] = view_to_json(v, root);
    }
    if (!q.fisheye_views.empty()) {
      jq["fisheye_views"] = json::object();
      for (const auto& [cam, v] : q.fisheye_views) jq["fisheye_views"][cam] = view_to_json(v, root);
    }
    if (q.mocap) jq["mocap"] = {{"file", relative_to(q.mocap->file, root)}, {"format", q.mocap->format}};
    if (q.calibration_board) jq["calibration_board"] = relative_to(*q.calibration_board, root);
    j["sequences"].push_back(jq);
  }
  validate_json(j, "session-manifest", "session '" + s.name + "' (being written)");
  return j;
}

fs::path write_session(const Session& s, const fs::path& dir) {
  fs::create_directories(dir);
  const json j = session_to_json(s, dir);
  const fs::path file = dir / "session.json";
  write_json_file(file, j);
  return file;
}

}  // namespace egocap::capture
