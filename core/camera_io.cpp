#include "core/camera_io.h"

#include <cmath>
#include <cstdint>
#include <fstream>
#include <iterator>
#include <sstream>

#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "core/error.h"
#include "core/json_io.h"
#include "core/text.h"

namespace egocap {
namespace fs = std::filesystem;
namespace {

/// The largest image side a camera file may give, pixels: far beyond any
/// sensor, small enough that sizes and pixel counts stay in int.
constexpr int kMaxImageSidePx = 1 << 16;

// ------------------------------------------------------ calib_results.txt --

struct Token {
  std::string text;
  int line;
};

/// Place value of the last digit of a decimal number as printed: 10^(exponent −
/// digits after the point). The coefficients' printing precision bounds how far
/// a file's polynomial is from the one the toolbox computed.
double last_digit_value(const std::string& text) {
  const auto e = text.find_first_of("eE");
  const std::string mantissa = text.substr(0, e);
  const auto point = mantissa.find('.');
  const int decimals = point == std::string::npos ? 0 : static_cast<int>(mantissa.size() - point - 1);
  int exponent = 0;
  if (e != std::string::npos) {
    try {
      exponent = std::stoi(text.substr(e + 1));
    } catch (const std::exception&) {
      exponent = 0;  // the number itself was read by std::stod; keep the mantissa's digits
    }
  }
  return std::pow(10.0, exponent - decimals);
}

class TokenReader {
 public:
  TokenReader(std::vector<Token> tokens, std::string file) : tokens_(std::move(tokens)), file_(std::move(file)) {}

  /// The next token as a number; `quantum`, when given, receives the place
  /// value of its last printed digit ("275.736226" -> 1e-6, "-2.06517e+02" -> 1e-3).
  double number(const char* block, double* quantum = nullptr) {
    if (pos_ >= tokens_.size())
      throw_input_error(file_, "file ends inside the {} block (truncated?)", block);
    const Token& t = tokens_[pos_++];
    if (quantum) *quantum = last_digit_value(t.text);
    try {
      size_t used = 0;
      const double v = std::stod(t.text, &used);
      if (used != t.text.size() || !std::isfinite(v)) throw std::invalid_argument("partial");
      return v;
    } catch (const std::exception&) {
      throw_input_error(file_, "line {}: '{}' is not a number (in the {} block)", t.line, t.text, block);
    }
  }
  int count(const char* block, int max_count) {
    const int line = pos_ < tokens_.size() ? tokens_[pos_].line : -1;
    const double v = number(block);
    if (v != std::floor(v) || v < 1 || v > max_count)
      throw_input_error(file_, "line {}: the {} block must start with its length (1..{}), got {}", line, block,
                        max_count, v);
    return static_cast<int>(v);
  }
  bool at_end() const { return pos_ >= tokens_.size(); }
  int line() const { return pos_ < tokens_.size() ? tokens_[pos_].line : -1; }

 private:
  std::vector<Token> tokens_;
  std::string file_;
  size_t pos_ = 0;
};

/// Below this (radians from the axis) a lens file describes no usable field of view.
constexpr double kMinUsableFovRad = 0.01;
constexpr const char* kFovTag = "egocap:max_angle_rad";
constexpr const char* kCircleTag = "egocap:image_circle_px";

}  // namespace

OCamCamera load_ocam_txt(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw_input_error(path.string(), "cannot open OCamCalib file");
  std::vector<Token> tokens;
  std::optional<double> stored_fov;
  std::optional<ImageCircle> stored_circle;
  std::string line;
  for (int line_no = 1; std::getline(in, line); ++line_no) {
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos) continue;
    if (line[first] == '#') {
      // Our own annotations (valid field of view, observed image circle), comments to other readers.
      if (const auto at = line.find(kFovTag); at != std::string::npos) {
        try {
          stored_fov = std::stod(line.substr(at + std::string(kFovTag).size()));
        } catch (const std::exception&) {
          throw_input_error(path.string(), "line {}: unreadable {} comment", line_no, kFovTag);
        }
      }
      if (const auto at = line.find(kCircleTag); at != std::string::npos) {
        std::istringstream values(line.substr(at + std::string(kCircleTag).size()));
        ImageCircle c;
        if (!(values >> c.centre_px.x() >> c.centre_px.y() >> c.radius_px) || !c.centre_px.allFinite() ||
            !(c.radius_px > 0) || !std::isfinite(c.radius_px))
          throw_input_error(path.string(), "line {}: unreadable {} comment (expected: centre u, centre v, radius, pixels)",
                            line_no, kCircleTag);
        stored_circle = c;
      }
      continue;
    }
    std::istringstream words(line);
    for (std::string w; words >> w;) tokens.push_back({w, line_no});
  }
  if (tokens.empty()) throw_input_error(path.string(), "no data: not an OCamCalib calib_results.txt");

  TokenReader reader(std::move(tokens), path.string());
  OCamCamera cam;
  const int n_pol = reader.count("direct polynomial", 64);
  for (int i = 0; i < n_pol; ++i) cam.pol.push_back(reader.number("direct polynomial"));
  const int n_inv = reader.count("inverse polynomial", 64);
  std::vector<double> invpol_rounding;  // half the last printed digit of each coefficient
  for (int i = 0; i < n_inv; ++i) {
    double quantum = 0;
    cam.invpol.push_back(reader.number("inverse polynomial", &quantum));
    invpol_rounding.push_back(0.5 * quantum);
  }
  cam.xc = reader.number("centre (row column)");
  cam.yc = reader.number("centre (row column)");
  cam.c = reader.number("affine (c d e)");
  cam.d = reader.number("affine (c d e)");
  cam.e = reader.number("affine (c d e)");
  const double h = reader.number("image size (height width)");
  const double w = reader.number("image size (height width)");
  if (!reader.at_end())
    throw_input_error(path.string(), "line {}: unexpected data after the image size block", reader.line());
  // The upper bound keeps the casts below defined (found by fuzz_ocam_txt:
  // "1.1e80" as a height was undefined behaviour in the cast to int).
  if (!(h >= 1 && w >= 1 && h <= kMaxImageSidePx && w <= kMaxImageSidePx) || h != std::floor(h) || w != std::floor(w))
    throw_input_error(path.string(), "image size must be two positive integers (height width) of at most {}, got {} {}",
                      kMaxImageSidePx, h, w);
  cam.height = static_cast<int>(h);
  cam.width = static_cast<int>(w);
  if (n_pol < 2) throw_input_error(path.string(), "direct polynomial needs at least 2 coefficients");
  if (!(cam.pol[0] < 0))
    throw_input_error(path.string(), "direct polynomial a0 must be negative (OCamCalib's z < 0 in front), got {}",
                      cam.pol[0]);
  if (std::abs(cam.c - cam.d * cam.e) < 1e-12)
    throw_input_error(path.string(), "affine parameters are singular (c - d*e = 0)");
  cam.image_circle = stored_circle;
  if (stored_fov) {
    if (!(*stored_fov > kMinUsableFovRad) || !(*stored_fov <= kPi))
      throw_input_error(path.string(), "{} comment: {} rad is not a field of view (expected (0.01, pi] from the axis)",
                        kFovTag, *stored_fov);
    cam.max_angle_rad = *stored_fov;
  } else {
    const ValidFovDerivation fov = cam.derive_valid_fov(0.05, invpol_rounding);
    if (cam.max_angle_rad <= kMinUsableFovRad)
      throw_input_error(path.string(), "the polynomials describe no usable field of view (the direct polynomial, {} "
                                       "terms, against the inverse one, {} terms): {}",
                        cam.pol.size(), cam.invpol.size(), fov.describe());
  }
  return cam;
}

void save_ocam_txt(const OCamCamera& cam, const fs::path& path) {
  auto join = [](const std::vector<double>& v) {
    std::string s = std::to_string(v.size());
    for (double x : v) s += fmt::format(" {:.17g}", x);
    return s;
  };
  std::string text;
  text += "#polynomial coefficients for the DIRECT mapping function (ocam_model.ss in MATLAB). These are used by "
          "cam2world\n\n";
  text += join(cam.pol) + " \n\n";
  text += "#polynomial coefficients for the inverse mapping function (ocam_model.invpol in MATLAB). These are used "
          "by world2cam\n\n";
  text += join(cam.invpol) + " \n\n";
  text += "#center: \"row\" and \"column\", starting from 0 (C convention)\n\n";
  text += fmt::format("{:.17g} {:.17g}\n\n", cam.xc, cam.yc);
  text += "#affine parameters \"c\", \"d\", \"e\"\n\n";
  text += fmt::format("{:.17g} {:.17g} {:.17g}\n\n", cam.c, cam.d, cam.e);
  text += "#image size: \"height\" and \"width\"\n\n";
  text += fmt::format("{} {}\n\n", cam.height, cam.width);
  text += fmt::format("# {} {:.17g}  (valid field of view: max angle from the optical axis, written by egocap)\n",
                      kFovTag, cam.max_angle_rad);
  if (cam.image_circle)
    text += fmt::format("# {} {:.17g} {:.17g} {:.17g}  (the lens's image circle: centre column, row, radius; "
                        "written by egocap)\n",
                        kCircleTag, cam.image_circle->centre_px.x(), cam.image_circle->centre_px.y(),
                        cam.image_circle->radius_px);
  write_text_file_atomic(path, text);
}

// ------------------------------------------------------------------ JSON --

namespace {

double json_number(const nlohmann::json& j, const char* key, const std::string& where) {
  if (!j.is_object() || !j.contains(key) || !j.at(key).is_number())
    throw_input_error(where, "field /{}: missing or not a number", key);
  return j.at(key).get<double>();
}

int json_positive_int(const nlohmann::json& j, const char* key, const std::string& where) {
  // Read as 64 bits: get<int>() wraps 4294967297 to 1.
  if (!j.is_object() || !j.contains(key) || !j.at(key).is_number_integer() || j.at(key).get<int64_t>() < 1 ||
      j.at(key).get<int64_t>() > kMaxImageSidePx)
    throw_input_error(where, "field /{}: missing or not a positive integer of at most {}", key, kMaxImageSidePx);
  return static_cast<int>(j.at(key).get<int64_t>());
}

std::vector<double> json_numbers(const nlohmann::json& j, const char* key, const std::string& where,
                                 size_t min_size, size_t max_size) {
  if (!j.is_object() || !j.contains(key) || !j.at(key).is_array())
    throw_input_error(where, "field /{}: missing or not an array", key);
  std::vector<double> out;
  for (const auto& v : j.at(key)) {
    if (!v.is_number()) throw_input_error(where, "field /{}: all entries must be numbers", key);
    out.push_back(v.get<double>());
  }
  if (out.size() < min_size || out.size() > max_size)
    throw_input_error(where, "field /{}: expected {}..{} numbers, got {}", key, min_size, max_size, out.size());
  return out;
}

}  // namespace

nlohmann::json camera_model_to_json(const CameraModel& model) {
  return std::visit(
      [](const auto& m) -> nlohmann::json {
        using T = std::decay_t<decltype(m)>;
        if constexpr (std::is_same_v<T, PinholeCamera>) {
          return {{"model", "pinhole"}, {"width", m.width}, {"height", m.height}, {"fx", m.fx},
                  {"fy", m.fy},         {"cx", m.cx},       {"cy", m.cy},         {"distortion", m.distortion}};
        } else {
          nlohmann::json j = {{"model", "ocamcalib"}, {"width", m.width},   {"height", m.height},
                              {"pol", m.pol},         {"invpol", m.invpol}, {"center_row", m.xc},
                              {"center_col", m.yc},   {"affine", {{"c", m.c}, {"d", m.d}, {"e", m.e}}},
                              {"max_angle_rad", m.max_angle_rad}};
          if (m.image_circle)
            j["image_circle"] = {{"centre_px", {m.image_circle->centre_px.x(), m.image_circle->centre_px.y()}},
                                 {"radius_px", m.image_circle->radius_px}};
          return j;
        }
      },
      model);
}

CameraModel camera_model_from_json(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object() || !j.contains("model") || !j.at("model").is_string())
    throw_input_error(where, "field /model: missing (expected \"pinhole\" or \"ocamcalib\")");
  const std::string kind = j.at("model").get<std::string>();
  if (kind == "pinhole") {
    PinholeCamera m;
    m.width = json_positive_int(j, "width", where);
    m.height = json_positive_int(j, "height", where);
    m.fx = json_number(j, "fx", where);
    m.fy = json_number(j, "fy", where);
    m.cx = json_number(j, "cx", where);
    m.cy = json_number(j, "cy", where);
    if (!(m.fx > 0 && m.fy > 0)) throw_input_error(where, "fields /fx, /fy: focal lengths must be positive");
    if (j.contains("distortion")) {
      const auto dist = json_numbers(j, "distortion", where, 0, 8);
      std::copy(dist.begin(), dist.end(), m.distortion.begin());
    }
    return m;
  }
  if (kind == "ocamcalib") {
    OCamCamera m;
    m.width = json_positive_int(j, "width", where);
    m.height = json_positive_int(j, "height", where);
    m.pol = json_numbers(j, "pol", where, 2, 64);
    m.invpol = json_numbers(j, "invpol", where, 1, 64);
    m.xc = json_number(j, "center_row", where);
    m.yc = json_number(j, "center_col", where);
    if (!j.contains("affine") || !j.at("affine").is_object())
      throw_input_error(where, "field /affine: missing (expected {{\"c\", \"d\", \"e\"}})");
    m.c = json_number(j.at("affine"), "c", where + " /affine");
    m.d = json_number(j.at("affine"), "d", where + " /affine");
    m.e = json_number(j.at("affine"), "e", where + " /affine");
    if (!(m.pol[0] < 0)) throw_input_error(where, "field /pol/0: a0 must be negative (OCamCalib convention)");
    if (j.contains("max_angle_rad")) {
      m.max_angle_rad = json_number(j, "max_angle_rad", where);
    } else {
      const ValidFovDerivation fov = m.derive_valid_fov();
      if (m.max_angle_rad <= kMinUsableFovRad)
        throw_input_error(where, "fields /pol, /invpol: the polynomials describe no usable field of view: {}",
                          fov.describe());
    }
    if (j.contains("image_circle")) {
      const auto& jc = j.at("image_circle");
      const auto centre = json_numbers(jc, "centre_px", where + " /image_circle", 2, 2);
      ImageCircle c{Vec2(centre[0], centre[1]), json_number(jc, "radius_px", where + " /image_circle")};
      if (!(c.radius_px > 0)) throw_input_error(where, "field /image_circle/radius_px: must be positive");
      m.image_circle = c;
    }
    return m;
  }
  throw_input_error(where, "field /model: unknown camera model '{}' (expected \"pinhole\" or \"ocamcalib\")", kind);
}

nlohmann::json rigid_to_json(const Rigid3& t) {
  const auto& q = t.rotation;
  return {{"rotation_wxyz", {q.w(), q.x(), q.y(), q.z()}},
          {"translation_m", {t.translation.x(), t.translation.y(), t.translation.z()}}};
}

Rigid3 rigid_from_json(const nlohmann::json& j, const std::string& where) {
  const auto q = json_numbers(j, "rotation_wxyz", where, 4, 4);
  const auto t = json_numbers(j, "translation_m", where, 3, 3);
  const Eigen::Quaterniond quat(q[0], q[1], q[2], q[3]);
  if (std::abs(quat.norm() - 1.0) > 1e-6)
    throw_input_error(where, "field /rotation_wxyz: not a unit quaternion (norm {})", quat.norm());
  return Rigid3(quat, Vec3(t[0], t[1], t[2]));
}

// ---------------------------------------------------- OpenCV FileStorage --

namespace {

// One line from an OpenCV exception (its `msg` ends in a newline). OpenCV 4.6's
// YAML parser swaps the fields: `err` holds the function, `func` the file, line
// and problem; both are kept.
std::string opencv_reason(const cv::Exception& e) { return e.func.empty() ? e.err : e.err + " (" + e.func + ")"; }

// Checks the !!opencv-matrix map (rows, cols, dt, data) before OpenCV reads it:
// OpenCV asserts on a data count that is not rows·cols·channels, and its
// assertion text names neither the file nor the field.
cv::Mat read_matrix(const cv::FileStorage& fs, const char* key, const std::string& file) {
  cv::Mat m;
  const cv::FileNode node = fs[key];
  if (node.empty()) return m;
  if (!node.isMap() || node["rows"].empty() || node["cols"].empty() || node["dt"].empty() || node["data"].empty())
    throw_input_error(file, "field {}: expected an !!opencv-matrix with rows, cols, dt and data", key);
  if (!node["rows"].isInt() || !node["cols"].isInt() || static_cast<int>(node["rows"]) < 1 ||
      static_cast<int>(node["cols"]) < 1)
    throw_input_error(file, "field {}: rows and cols must be positive integers", key);
  const int rows = static_cast<int>(node["rows"]), cols = static_cast<int>(node["cols"]);
  const std::string dt = static_cast<std::string>(node["dt"]);
  // dt is OpenCV's element code: an optional channel count, then the type letter ("d", "3f").
  const int channels = !dt.empty() && dt[0] >= '1' && dt[0] <= '9' ? dt[0] - '0' : 1;
  const size_t values = node["data"].isSeq() ? node["data"].size() : 1;
  if (values != static_cast<size_t>(rows) * cols * channels)
    throw_input_error(file, "field {}: rows: {} and cols: {} need {} values, data has {}", key, rows, cols,
                      static_cast<size_t>(rows) * cols * channels, values);
  try {
    node >> m;
  } catch (const cv::Exception& e) {
    throw_input_error(file, "field {}: not a matrix OpenCV can read: {}", key, opencv_reason(e));
  }
  if (!m.empty()) m.convertTo(m, CV_64F);
  return m;
}

/// OpenCV 4.6's YAML parser never returns on some malformed lines (found by
/// fuzz_camera_yaml, the same in Debian's python3-opencv): after a mapping
/// indented by k columns, a line indented by fewer than k that holds a '-'
/// ("x# -" with no colon, 19 bytes; "e: -", 20 bytes), or a second document
/// ("  x: 1\n---\n  -"). The files it writes hold one document of only
/// `key: value` lines, comments, directives, "- " list items and the
/// continuation lines of a [ ... ] or { ... } flow, and never a line indented
/// less than the first key (in YAML a dedent below the root mapping is no
/// document at all): anything else is refused here, naming the line, before
/// OpenCV sees it.
void check_opencv_yaml_lines(const std::string& text, const std::string& file) {
  int depth = 0;  // open [ and { across lines, outside quotes
  int root_indent = -1, root_line = 0;  // the first key's indentation and line
  size_t line_start = 0;
  for (int line = 1; line_start < text.size(); ++line) {
    size_t end = text.find('\n', line_start);
    if (end == std::string::npos) end = text.size();
    const std::string_view l(text.data() + line_start, end - line_start);
    const size_t first = l.find_first_not_of(" \t\r");
    if (depth == 0 && first != std::string_view::npos) {
      const std::string_view body = l.substr(first);
      // A marker ("---", "...") and a list item ("- x") end at a blank; a line
      // that only starts with dashes ("----n: 1") is neither, nor a key (the
      // third hang: OpenCV 4.6 never returns on "----n: 1.0\n----\n").
      const auto ends_at = [&](size_t n) { return body.size() == n || body[n] == ' ' || body[n] == '\t' || body[n] == '\r'; };
      const bool marker = (body.substr(0, 3) == "---" || body.substr(0, 3) == "...") && ends_at(3);
      const bool list_item = body[0] == '-' && ends_at(1);
      const bool key_value = body[0] != '-' && body.find(':') < body.find('#');
      const bool fine = body[0] == '#' || (first == 0 && body[0] == '%') || marker || list_item || body[0] == '[' ||
                        body[0] == '{' || key_value;
      if (!fine)
        throw_input_error(file, "line {}: expected `key: value`, a comment or a list item, got '{}'", line,
                          std::string(body.substr(0, 40)));
      // A second document: OpenCV writes one, and 4.6 never returns on an
      // indented mapping followed by "---" and a list item ("  x: 1\n---\n  -",
      // the fourth hang).
      if (marker && body[0] == '-' && root_indent >= 0)
        throw_input_error(file, "line {}: a second YAML document ('---' after line {}'s content): a camera file holds one",
                          line, root_line);
      const bool content = body[0] != '#' && body[0] != '%' && !marker;
      if (content && root_indent < 0) {
        root_indent = static_cast<int>(first);
        root_line = line;
      } else if (content && static_cast<int>(first) < root_indent) {
        throw_input_error(file, "line {}: indented by {} columns, less than the first key (line {}, {} columns)",
                          line, first, root_line, root_indent);
      }
    }
    char quote = 0;
    for (const char c : l) {
      if (quote) {
        if (c == quote) quote = 0;
      } else if (c == '"' || c == '\'') {
        quote = c;
      } else if (c == '#') {
        break;
      } else if (c == '[' || c == '{') {
        ++depth;
      } else if (c == ']' || c == '}') {
        depth = std::max(0, depth - 1);
      }
    }
    line_start = end + 1;
  }
}

CameraCalibration load_opencv_file(const fs::path& path) {
  const std::string file = path.string();
  {
    // What OpenCV 4.6's parser does not survive (found by fuzz_camera_xml,
    // SEGVs in cv::FileStorage::open): a NUL byte, which it takes for the end
    // of its buffer, and, in XML, a file that ends inside a tag ("<?xml l=":
    // its skipSpaces returns a null pointer at the end, which the tag parser
    // reads). A YAML/XML camera file is text, its tags closed.
    std::ifstream in(path, std::ios::binary);
    if (!in) throw_input_error(file, "cannot open OpenCV calibration file");
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (const size_t nul = text.find('\0'); nul != std::string::npos)
      throw_input_error(file, "byte {} is NUL: not a YAML/XML text file", nul);
    if (lower_extension(path) == ".xml") {
      for (size_t i = text.find('<'); i != std::string::npos; i = text.find('<', i)) {
        size_t end = std::string::npos;
        if (text.compare(i, 4, "<!--") == 0) {
          end = text.find("-->", i + 4);
          if (end != std::string::npos) end += 2;
        } else {
          char quote = 0;
          for (size_t j = i + 1; j < text.size() && end == std::string::npos; ++j) {
            const char c = text[j];
            if (quote) {
              if (c == quote) quote = 0;
            } else if (c == '"' || c == '\'') {
              quote = c;
            } else if (c == '>') {
              end = j;
            }
          }
        }
        if (end == std::string::npos) throw_input_error(file, "byte {}: an XML tag or comment that does not end", i);
        i = end + 1;
      }
    } else {
      check_opencv_yaml_lines(text, file);
    }
  }
  cv::FileStorage store;
  try {
    if (!store.open(file, cv::FileStorage::READ)) throw_input_error(file, "cannot open OpenCV calibration file");
  } catch (const cv::Exception& e) {
    throw_input_error(file, "not a readable OpenCV YAML/XML file: {}", opencv_reason(e));
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& e) {
    // OpenCV's parser lets standard exceptions through too (found by
    // fuzz_camera_yaml: std::length_error for a key ":cols").
    throw_input_error(file, "not a readable OpenCV YAML/XML file: {}", e.what());
  }
  try {
    CameraCalibration cal;
    cal.name = path.stem().string();
    if (!store["camera_name"].empty()) cal.name = static_cast<std::string>(store["camera_name"]);
    PinholeCamera m;
    cv::Mat k = read_matrix(store, "camera_matrix", file);
    if (k.empty()) k = read_matrix(store, "cameraMatrix", file);
    if (k.empty()) throw_input_error(file, "field camera_matrix: missing (expected a 3x3 matrix)");
    if (k.rows != 3 || k.cols != 3)
      throw_input_error(file, "field camera_matrix: expected a 3x3 matrix, got {}x{}", k.rows, k.cols);
    m.fx = k.at<double>(0, 0);
    m.fy = k.at<double>(1, 1);
    m.cx = k.at<double>(0, 2);
    m.cy = k.at<double>(1, 2);
    if (!(m.fx > 0 && m.fy > 0)) throw_input_error(file, "field camera_matrix: focal lengths must be positive");
    if (std::abs(k.at<double>(0, 1)) > 1e-12)
      throw_input_error(file, "field camera_matrix: skew is not supported (K[0][1] = {})", k.at<double>(0, 1));
    cv::Mat d = read_matrix(store, "distortion_coefficients", file);
    if (d.empty()) d = read_matrix(store, "distCoeffs", file);
    if (!d.empty()) {
      if (d.rows != 1 && d.cols != 1)
        throw_input_error(file, "field distortion_coefficients: expected a vector, got {}x{}", d.rows, d.cols);
      const int n = static_cast<int>(d.total());
      if (n != 4 && n != 5 && n != 8 && n != 12 && n != 14)
        throw_input_error(file, "field distortion_coefficients: expected 4, 5, 8, 12 or 14 values, got {}", n);
      for (int i = 0; i < n; ++i) {
        const double v = d.at<double>(i);
        if (i < 8) {
          m.distortion[i] = v;
        } else if (v != 0.0) {
          throw_input_error(file, "field distortion_coefficients: thin-prism/tilt terms (index {}) are not supported",
                            i);
        }
      }
    }
    m.width = static_cast<int>(store["image_width"]);
    m.height = static_cast<int>(store["image_height"]);
    if (m.width < 1 || m.height < 1 || m.width > kMaxImageSidePx || m.height > kMaxImageSidePx)
      throw_input_error(file, "fields image_width/image_height: missing or not in 1..{}", kMaxImageSidePx);
    cal.model = m;

    cv::Mat rvec = read_matrix(store, "rvec", file), tvec = read_matrix(store, "tvec", file);
    cv::Mat rmat = read_matrix(store, "R", file), tmat = read_matrix(store, "T", file);
    if (!rvec.empty() || !tvec.empty()) {
      if (rvec.total() != 3 || tvec.total() != 3)
        throw_input_error(file, "fields rvec/tvec: expected 3 values each (cam_from_world)");
      cal.cam_from_world = Rigid3::from_rotation_vector(
          Vec3(rvec.at<double>(0), rvec.at<double>(1), rvec.at<double>(2)),
          Vec3(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)));
    } else if (!rmat.empty() || !tmat.empty()) {
      if (rmat.rows != 3 || rmat.cols != 3 || tmat.total() != 3)
        throw_input_error(file, "fields R/T: expected a 3x3 rotation and 3 translation values");
      Mat3 r;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) r(i, j) = rmat.at<double>(i, j);
      if ((r * r.transpose() - Mat3::Identity()).norm() > 1e-6 || r.determinant() < 0)
        throw_input_error(file, "field R: not a rotation matrix");
      cal.cam_from_world = Rigid3(r, Vec3(tmat.at<double>(0), tmat.at<double>(1), tmat.at<double>(2)));
    }
    return cal;
  } catch (const cv::Exception& e) {
    throw_input_error(file, "malformed OpenCV calibration file: {}", opencv_reason(e));
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& e) {
    throw_input_error(file, "malformed OpenCV calibration file: {}", e.what());
  }
}

void save_opencv_file(const CameraCalibration& cal, const fs::path& path) {
  const auto* m = std::get_if<PinholeCamera>(&cal.model);
  if (!m) throw_input_error(path.string(), "OpenCV YAML/XML can only hold pinhole cameras; use .txt or .json");
  // Built in memory (the name only picks YAML or XML) and written by
  // write_file_atomic: cv::FileStorage does not report a failed file write.
  std::string text;
  {
    cv::FileStorage out(path.filename().string(), cv::FileStorage::WRITE | cv::FileStorage::MEMORY);
    if (!out.isOpened()) throw_input_error(path.string(), "cannot write calibration file");
    out << "camera_name" << cal.name;
    out << "image_width" << m->width << "image_height" << m->height;
    const cv::Mat k = (cv::Mat_<double>(3, 3) << m->fx, 0, m->cx, 0, m->fy, m->cy, 0, 0, 1);
    out << "camera_matrix" << k;
    const bool rational = m->distortion[5] != 0 || m->distortion[6] != 0 || m->distortion[7] != 0;
    cv::Mat d(rational ? 8 : 5, 1, CV_64F);
    for (int i = 0; i < d.rows; ++i) d.at<double>(i) = m->distortion[i];
    out << "distortion_coefficients" << d;
    if (cal.cam_from_world) {
      const Vec3 r = cal.cam_from_world->rotation_vector(), t = cal.cam_from_world->translation;
      out << "rvec" << (cv::Mat_<double>(3, 1) << r.x(), r.y(), r.z());
      out << "tvec" << (cv::Mat_<double>(3, 1) << t.x(), t.y(), t.z());
    }
    text = out.releaseAndGetString();
  }
  write_text_file_atomic(path, text);
}

}  // namespace

CameraCalibration load_camera_file(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec))
    throw_input_error(path.string(), "camera file {}",
                      ec && ec != std::errc::no_such_file_or_directory ? "cannot be opened: " + ec.message()
                                                                       : std::string("does not exist"));
  const std::string ext = lower_extension(path);
  if (ext == ".txt") {
    CameraCalibration cal;
    cal.name = path.stem().string();
    cal.model = load_ocam_txt(path);
    return cal;
  }
  if (ext == ".json") {
    const nlohmann::json j = read_json_file(path);
    const std::string where = path.string();
    // (j.value() below throws nlohmann's type_error on anything but an
    // object: found by fuzz_camera_json on a file holding one number.)
    if (!j.is_object()) throw_input_error(where, "expected a JSON object (a camera model), got {}", j.type_name());
    CameraCalibration cal;
    cal.name = path.stem().string();
    if (j.contains("name")) {
      // (j.value() threw nlohmann's type_error for a number: fuzz_camera_json.)
      if (!j.at("name").is_string()) throw_input_error(where, "field /name: expected a string");
      cal.name = j.at("name").get<std::string>();
    }
    if (j.contains("model") && j.at("model").is_object()) {
      cal.model = camera_model_from_json(j.at("model"), where + " /model");
      if (j.contains("cam_from_world")) cal.cam_from_world = rigid_from_json(j.at("cam_from_world"), where + " /cam_from_world");
    } else {
      cal.model = camera_model_from_json(j, where);
    }
    return cal;
  }
  if (ext == ".yml" || ext == ".yaml" || ext == ".xml") return load_opencv_file(path);
  throw_input_error(path.string(), "unknown camera file type '{}' (expected .txt (OCamCalib), .json, .yml/.yaml/.xml)",
                    ext);
}

void save_camera_file(const CameraCalibration& cal, const fs::path& path) {
  const std::string ext = lower_extension(path);
  if (ext == ".txt") {
    const auto* m = std::get_if<OCamCamera>(&cal.model);
    if (!m) throw_input_error(path.string(), ".txt is OCamCalib's format and holds only omnidirectional models");
    save_ocam_txt(*m, path);
  } else if (ext == ".json") {
    nlohmann::json j = {{"name", cal.name}, {"model", camera_model_to_json(cal.model)}};
    if (cal.cam_from_world) j["cam_from_world"] = rigid_to_json(*cal.cam_from_world);
    write_json_file(path, j);
  } else if (ext == ".yml" || ext == ".yaml" || ext == ".xml") {
    save_opencv_file(cal, path);
  } else {
    throw_input_error(path.string(), "unknown camera file type '{}'", ext);
  }
}

}  // namespace egocap
