#include "annotate/bvh.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "core/error.h"
#include "core/json_io.h"
#include "core/text.h"

namespace egocap::annotate {
namespace {

bool parse_double(std::string_view s, double* out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const char* end = s.data() + s.size();
  auto [ptr, ec] = std::from_chars(s.data(), end, *out);
  return ec == std::errc() && ptr == end && std::isfinite(*out);
}

struct Token {
  std::string text;
  int line = 0;
};

// Splits the text into whitespace-separated tokens with their line numbers.
// Braces are tokens of their own even when glued to a word ("{OFFSET").
class Tokenizer {
 public:
  Tokenizer(const std::string& text, std::string source) : text_(text), source_(std::move(source)) {}

  bool next(Token* tok) {
    while (pos_ < text_.size()) {
      const char c = text_[pos_];
      if (c == '\n') {
        ++line_;
        ++pos_;
      } else if (std::isspace(static_cast<unsigned char>(c))) {
        ++pos_;
      } else {
        break;
      }
    }
    if (pos_ >= text_.size()) return false;
    tok->line = line_;
    const char c = text_[pos_];
    if (c == '{' || c == '}') {
      tok->text = std::string(1, c);
      ++pos_;
      return true;
    }
    const size_t start = pos_;
    while (pos_ < text_.size() && !std::isspace(static_cast<unsigned char>(text_[pos_])) && text_[pos_] != '{' &&
           text_[pos_] != '}')
      ++pos_;
    tok->text = text_.substr(start, pos_ - start);
    return true;
  }

  Token expect_any(const char* what) {
    Token t;
    if (!next(&t)) throw_input_error(source_, "line {}: unexpected end of file, expected {}", line_, what);
    return t;
  }
  void expect_word(const char* word) {
    Token t = expect_any(word);
    if (ascii_lower(t.text) != ascii_lower(word)) throw_input_error(source_, "line {}: expected '{}', got '{}'", t.line, word, t.text);
  }
  double expect_number(const char* what) {
    Token t = expect_any(what);
    double v = 0;
    if (!parse_double(t.text, &v)) throw_input_error(source_, "line {}: bad number '{}' ({})", t.line, t.text, what);
    return v;
  }
  int line() const { return line_; }
  size_t pos() const { return pos_; }

 private:
  const std::string& text_;
  std::string source_;
  size_t pos_ = 0;
  int line_ = 1;
};

void parse_joint(Tokenizer& tz, const std::string& src, Bvh& bvh, int parent, std::string name, int* channel_count,
                 int depth) {
  if (depth > 256) throw_input_error(src, "line {}: hierarchy nested deeper than 256 levels", tz.line());
  tz.expect_word("{");
  BvhJoint joint;
  joint.name = std::move(name);
  joint.parent = parent;
  const int index = static_cast<int>(bvh.joints.size());
  bvh.joints.push_back(joint);
  bool have_offset = false;
  while (true) {
    Token t = tz.expect_any("OFFSET, CHANNELS, JOINT, End Site or '}'");
    const std::string kw = ascii_lower(t.text);
    if (kw == "}") break;
    if (kw == "offset") {
      Vec3 o;
      for (int i = 0; i < 3; ++i) o[i] = tz.expect_number("OFFSET value");
      bvh.joints[index].offset_m = o;
      have_offset = true;
    } else if (kw == "channels") {
      const double n = tz.expect_number("channel count");
      if (n < 0 || n > 6 || n != std::floor(n))
        throw_input_error(src, "line {}: CHANNELS count {} of joint '{}' must be an integer 0..6", t.line, n,
                          bvh.joints[index].name);
      bvh.joints[index].channels.clear();
      bvh.joints[index].first_channel = *channel_count;
      for (int i = 0; i < static_cast<int>(n); ++i) {
        Token c = tz.expect_any("channel name");
        BvhChannel ch;
        if (!bvh_channel_from_string(c.text, &ch))
          throw_input_error(src,
                            "line {}: unknown channel '{}' of joint '{}' (expected Xposition, Yposition, Zposition, "
                            "Xrotation, Yrotation or Zrotation)",
                            c.line, c.text, bvh.joints[index].name);
        for (BvhChannel prev : bvh.joints[index].channels)
          if (prev == ch)
            throw_input_error(src, "line {}: channel '{}' listed twice on joint '{}'", c.line, c.text,
                              bvh.joints[index].name);
        bvh.joints[index].channels.push_back(ch);
      }
      *channel_count += static_cast<int>(n);
    } else if (kw == "joint") {
      Token n = tz.expect_any("joint name");
      parse_joint(tz, src, bvh, index, n.text, channel_count, depth + 1);
    } else if (kw == "end") {
      tz.expect_word("Site");
      Token brace = tz.expect_any("'{'");
      std::string end_name = bvh.joints[index].name + ".end";
      if (brace.text != "{") {  // some exporters name their End Sites: "End Site nameEnd {"
        brace = tz.expect_any("'{'");
        if (brace.text != "{") throw_input_error(src, "line {}: expected '{{' after End Site", brace.line);
      }
      BvhJoint site;
      site.name = end_name;
      site.parent = index;
      site.is_end_site = true;
      site.first_channel = *channel_count;
      tz.expect_word("OFFSET");
      for (int i = 0; i < 3; ++i) site.offset_m[i] = tz.expect_number("End Site OFFSET value");
      tz.expect_word("}");
      bvh.joints.push_back(site);
    } else {
      throw_input_error(src, "line {}: unexpected '{}' in joint '{}' (expected OFFSET, CHANNELS, JOINT, End Site or '}}')",
                        t.line, t.text, bvh.joints[index].name);
    }
  }
  if (!have_offset) throw_input_error(src, "joint '{}' has no OFFSET", bvh.joints[index].name);
}

// The body's nodes: below the chain of single-child nodes that starts at a root.
// Exporters put a ground or reference node above the hips (Bandai-Namco's
// `joint_Root`, MotionBuilder's `Reference`), sometimes metres away from the
// body; the body begins at the first node with two or more children (the hips:
// legs and spine). With several roots, the one whose body has the most nodes.
// Returns the index of that first branching node (the whole chain's last node
// when nothing branches).
int body_top(const Bvh& bvh) {
  std::vector<std::vector<int>> children(bvh.joints.size());
  for (size_t j = 0; j < bvh.joints.size(); ++j)
    if (bvh.joints[j].parent >= 0) children[bvh.joints[j].parent].push_back(static_cast<int>(j));
  std::vector<int> subtree(bvh.joints.size(), 1);  // parents come before children
  for (size_t j = bvh.joints.size(); j-- > 0;)
    if (bvh.joints[j].parent >= 0) subtree[bvh.joints[j].parent] += subtree[j];
  int best = -1;
  for (size_t r = 0; r < bvh.joints.size(); ++r) {
    if (bvh.joints[r].parent >= 0) continue;
    int top = static_cast<int>(r);
    while (children[top].size() == 1) top = children[top][0];
    if (best < 0 || subtree[top] > subtree[best]) best = top;
  }
  return best;
}

// Largest distance between two of the body's nodes (file units): a standing
// body's head-to-toe, a T-pose's fingertip-to-opposite-toe (1.0-1.2 times the
// height). Taken in the rest pose (OFFSETs) and in the first motion frame (FK),
// the larger of the two: files with position channels on every joint may leave
// the OFFSETs meaningless (a splayed or collapsed rest pose), and a first frame
// may be crouched. A distance is unchanged by the pose of the ground node.
double body_height(const Bvh& bvh) {
  const int top = body_top(bvh);
  std::vector<bool> in_body(bvh.joints.size(), false);
  for (size_t j = 0; j < bvh.joints.size(); ++j)
    in_body[j] = static_cast<int>(j) == top || (bvh.joints[j].parent >= 0 && in_body[bvh.joints[j].parent]);
  const auto diameter = [&](const std::vector<Vec3>& p) {
    double d2 = 0;
    for (size_t a = 0; a < p.size(); ++a)
      if (in_body[a])
        for (size_t b = a + 1; b < p.size(); ++b)
          if (in_body[b]) d2 = std::max(d2, (p[a] - p[b]).squaredNorm());
    return std::sqrt(d2);
  };
  std::vector<Vec3> rest(bvh.joints.size());
  for (size_t j = 0; j < bvh.joints.size(); ++j)
    rest[j] = bvh.joints[j].offset_m + (bvh.joints[j].parent >= 0 ? rest[bvh.joints[j].parent] : Vec3::Zero());
  double h = diameter(rest);
  if (bvh.num_frames > 0) {
    std::vector<Vec3> first;
    for (const Rigid3& x : bvh_forward_kinematics_row(bvh, bvh.motion.data())) first.push_back(x.translation);
    h = std::max(h, diameter(first));
  }
  return h;
}

std::string fmt_num(double v, int precision) {
  if (v == 0) return "0";
  std::string s = fmt::format("{:.{}g}", v, precision);
  return s;
}

}  // namespace

bool bvh_channel_from_string(const std::string& s, BvhChannel* out) {
  static const char* names[] = {"xposition", "yposition", "zposition", "xrotation", "yrotation", "zrotation"};
  const std::string l = ascii_lower(s);
  for (int i = 0; i < 6; ++i)
    if (l == names[i]) {
      *out = static_cast<BvhChannel>(i);
      return true;
    }
  return false;
}

const char* bvh_channel_name(BvhChannel c) {
  static const char* names[] = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"};
  return names[static_cast<int>(c)];
}

int Bvh::find(const std::string& name) const {
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == name) return static_cast<int>(i);
  return -1;
}

double metres_per_unit_from_string(const std::string& units, const std::string& where) {
  const std::string u = ascii_lower(units);
  if (u == "m" || u == "metre" || u == "meter" || u == "metres" || u == "meters") return 1.0;
  if (u == "cm") return 0.01;
  if (u == "mm") return 0.001;
  if (u == "in" || u == "inch" || u == "inches") return 0.0254;
  if (u == "cmu") return 0.056444;
  double v = 0;
  if (parse_double(u, &v) && v > 0) return v;
  throw_input_error(where, "units '{}' not understood (expected m, cm, mm, in, cmu or a positive number of metres)",
                    units);
}

Eigen::Quaterniond bvh_rotation(const std::vector<BvhChannel>& channels, const double* values_deg) {
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  for (size_t i = 0; i < channels.size(); ++i) {
    const int c = static_cast<int>(channels[i]);
    if (c < 3) continue;
    const double a = deg_to_rad(values_deg[i]);
    const Vec3 axis = Vec3::Unit(c - 3);
    q = q * Eigen::Quaterniond(Eigen::AngleAxisd(a, axis));
  }
  return q.normalized();
}

Rigid3 bvh_local_transform(const Bvh& bvh, int j, const double* row) {
  const BvhJoint& joint = bvh.joints[j];
  if (joint.channels.empty()) return Rigid3(Eigen::Quaterniond::Identity(), joint.offset_m);
  const double* v = row + joint.first_channel;
  Vec3 t = joint.offset_m;
  for (size_t i = 0; i < joint.channels.size(); ++i) {
    const int c = static_cast<int>(joint.channels[i]);
    if (c >= 3) continue;
    if (bvh.position_policy == BvhPositionPolicy::kAddToOffset)
      t[c] += v[i];
    else
      t[c] = v[i];
  }
  Rigid3 out;
  out.rotation = bvh_rotation(joint.channels, v);
  out.translation = t;
  return out;
}

std::vector<Rigid3> bvh_forward_kinematics_row(const Bvh& bvh, const double* row) {
  std::vector<Rigid3> world(bvh.joints.size());
  for (size_t j = 0; j < bvh.joints.size(); ++j) {
    const Rigid3 local = bvh_local_transform(bvh, static_cast<int>(j), row);
    const int p = bvh.joints[j].parent;
    world[j] = p >= 0 ? world[p] * local : local;
  }
  return world;
}

std::vector<Rigid3> bvh_forward_kinematics(const Bvh& bvh, int frame) {
  if (frame < 0 || frame >= bvh.num_frames)
    throw_input_error(bvh.source, "frame {} out of range (file has {} frames)", frame, bvh.num_frames);
  return bvh_forward_kinematics_row(bvh, bvh.motion.data() + static_cast<size_t>(frame) * bvh.num_channels);
}

std::vector<Rigid3> bvh_forward_kinematics_at(const Bvh& bvh, double t_s) {
  const double eps = 1e-9;
  if (bvh.num_frames == 0) throw_input_error(bvh.source, "no motion frames");
  if (!(t_s >= -eps && t_s <= bvh.duration_s() + eps))
    throw_input_error(bvh.source, "time {:.6f} s outside the clip [0, {:.6f}] s", t_s, bvh.duration_s());
  const double x = std::clamp(t_s / bvh.frame_time_s, 0.0, static_cast<double>(bvh.num_frames - 1));
  int f0 = static_cast<int>(std::floor(x));
  if (f0 >= bvh.num_frames - 1) f0 = std::max(0, bvh.num_frames - 2);
  const double s = bvh.num_frames > 1 ? x - f0 : 0.0;
  if (bvh.num_frames == 1 || s <= 0) return bvh_forward_kinematics(bvh, f0);
  const int f1 = f0 + 1;
  const double* r0 = bvh.motion.data() + static_cast<size_t>(f0) * bvh.num_channels;
  const double* r1 = bvh.motion.data() + static_cast<size_t>(f1) * bvh.num_channels;
  std::vector<Rigid3> world(bvh.joints.size());
  for (size_t j = 0; j < bvh.joints.size(); ++j) {
    const Rigid3 a = bvh_local_transform(bvh, static_cast<int>(j), r0);
    const Rigid3 b = bvh_local_transform(bvh, static_cast<int>(j), r1);
    // Local rotations slerped, local translations (offset or position channels) linear.
    const Rigid3 local = interpolate(a, b, s);
    const int p = bvh.joints[j].parent;
    world[j] = p >= 0 ? world[p] * local : local;
  }
  return world;
}

Bvh parse_bvh(const std::string& text, const std::string& source, const BvhReadOptions& options) {
  Bvh bvh;
  bvh.source = source;
  bvh.position_policy = options.position_policy;
  Tokenizer tz(text, source);
  tz.expect_word("HIERARCHY");
  int channel_count = 0;
  Token t;
  while (true) {
    t = tz.expect_any("ROOT or MOTION");
    const std::string kw = ascii_lower(t.text);
    if (kw == "root") {
      Token n = tz.expect_any("root name");
      parse_joint(tz, source, bvh, -1, n.text, &channel_count, 0);
    } else if (kw == "motion") {
      break;
    } else {
      throw_input_error(source, "line {}: expected ROOT or MOTION, got '{}'", t.line, t.text);
    }
  }
  if (bvh.joints.empty()) throw_input_error(source, "line {}: MOTION before any ROOT", t.line);
  for (size_t i = 0; i < bvh.joints.size(); ++i)
    for (size_t k = 0; k < i; ++k)
      if (bvh.joints[i].name == bvh.joints[k].name)
        throw_input_error(source, "joint name '{}' used twice", bvh.joints[i].name);
  bvh.num_channels = channel_count;

  // "Frames: N" and "Frame Time: dt" (the colon may be glued or separate).
  auto read_header_number = [&](const char* label, const std::vector<std::string>& words) {
    for (size_t i = 0; i < words.size(); ++i) {
      Token w = tz.expect_any(label);
      std::string lw = ascii_lower(w.text);
      const bool last = i + 1 == words.size();
      if (last) {
        if (lw == words[i] + ":") continue;
        if (lw == words[i]) {
          Token colon = tz.expect_any("':'");
          if (colon.text != ":") throw_input_error(source, "line {}: expected ':' after {}", colon.line, label);
          continue;
        }
      } else if (lw == words[i]) {
        continue;
      }
      throw_input_error(source, "line {}: expected '{}:', got '{}'", w.line, label, w.text);
    }
    return tz.expect_number(label);
  };
  const int frames_line = tz.line();
  const double frames = read_header_number("Frames", {"frames"});
  if (frames < 0 || frames != std::floor(frames) || frames > 1e8)
    throw_input_error(source, "line {}: Frames must be a non-negative integer, got {}", frames_line, frames);
  const int ft_line = tz.line();
  bvh.frame_time_s = read_header_number("Frame Time", {"frame", "time"});
  if (!(bvh.frame_time_s > 0))
    throw_input_error(source, "line {}: Frame Time must be > 0 seconds, got {}", ft_line, bvh.frame_time_s);
  bvh.num_frames = static_cast<int>(frames);

  // Motion: one frame per non-empty line from here.
  size_t pos = tz.pos();
  int line = tz.line();
  // Skip the rest of the Frame Time line.
  while (pos < text.size() && text[pos] != '\n') {
    if (!std::isspace(static_cast<unsigned char>(text[pos])))
      throw_input_error(source, "line {}: unexpected text after Frame Time", line);
    ++pos;
  }
  bvh.motion.reserve(static_cast<size_t>(bvh.num_frames) * channel_count);
  int frame = 0;
  std::vector<double> row;
  while (pos < text.size()) {
    if (text[pos] == '\n') {
      ++pos;
      ++line;
    }
    const size_t eol = std::min(text.find('\n', pos), text.size());
    std::string_view l(text.data() + pos, eol - pos);
    row.clear();
    size_t i = 0;
    while (i < l.size()) {
      while (i < l.size() && std::isspace(static_cast<unsigned char>(l[i]))) ++i;
      if (i >= l.size()) break;
      size_t j = i;
      while (j < l.size() && !std::isspace(static_cast<unsigned char>(l[j]))) ++j;
      double v = 0;
      if (!parse_double(l.substr(i, j - i), &v))
        throw_input_error(source, "line {}: frame {}: bad number '{}' (column {})", line, frame,
                          std::string(l.substr(i, j - i)), row.size() + 1);
      row.push_back(v);
      i = j;
    }
    pos = eol;
    if (row.empty()) continue;
    if (frame >= bvh.num_frames)
      throw_input_error(source, "line {}: more motion lines than 'Frames: {}' announces", line, bvh.num_frames);
    if (static_cast<int>(row.size()) != channel_count)
      throw_input_error(source, "line {}: frame {} has {} values, expected {} (the sum of the CHANNELS counts)", line,
                        frame, row.size(), channel_count);
    bvh.motion.insert(bvh.motion.end(), row.begin(), row.end());
    ++frame;
  }
  if (frame != bvh.num_frames)
    throw_input_error(source, "line {}: 'Frames: {}' announced but the file has {} motion lines", line,
                      bvh.num_frames, frame);

  // Units: scale offsets and position channels to metres.
  double scale = 1;
  if (ascii_lower(options.units) == "auto") {
    const double h = body_height(bvh);
    // Plausible human sizes (roughly 1.0-2.5 m): accept the unit whose
    // interpretation lands there; the ranges do not overlap.
    if (h >= 0.8 && h <= 2.6)
      scale = 1.0;
    else if (h >= 80 && h <= 260)
      scale = 0.01;
    else if (h >= 800 && h <= 2600)
      scale = 0.001;
    else
      throw_input_error(source,
                        "cannot guess the units: the body ('{}' and below) is {:.4g} units tall (not a human size "
                        "in m, cm or mm); give the units (m, cm, mm, in, cmu or metres per unit)",
                        bvh.joints[body_top(bvh)].name, h);
  } else {
    scale = metres_per_unit_from_string(options.units, source);
  }
  bvh.metres_per_unit = scale;
  for (auto& j : bvh.joints) j.offset_m *= scale;
  for (const auto& j : bvh.joints)
    for (size_t c = 0; c < j.channels.size(); ++c)
      if (static_cast<int>(j.channels[c]) < 3)
        for (int f = 0; f < bvh.num_frames; ++f)
          bvh.motion[static_cast<size_t>(f) * channel_count + j.first_channel + c] *= scale;
  return bvh;
}

Bvh read_bvh(const std::filesystem::path& path, const BvhReadOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw_input_error(path.string(), "cannot open BVH file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_bvh(ss.str(), path.string(), options);
}

std::string format_bvh(const Bvh& bvh, const BvhWriteOptions& options) {
  const double inv = 1.0 / options.metres_per_unit;
  const int p = options.precision;
  std::string out = "HIERARCHY\n";
  // children lists
  std::vector<std::vector<int>> children(bvh.joints.size());
  std::vector<int> roots;
  for (size_t j = 0; j < bvh.joints.size(); ++j) {
    if (bvh.joints[j].parent < 0)
      roots.push_back(static_cast<int>(j));
    else
      children[bvh.joints[j].parent].push_back(static_cast<int>(j));
  }
  // Columns must follow the write order (depth-first, file order): remember the mapping.
  std::vector<int> column_order;
  auto write = [&](auto&& self, int j, int depth) -> void {
    const BvhJoint& jt = bvh.joints[j];
    const std::string ind(static_cast<size_t>(depth) * 2, ' ');
    const Vec3 o = jt.offset_m * inv;
    const std::string offset =
        fmt::format("{}  OFFSET {} {} {}\n", ind, fmt_num(o.x(), p), fmt_num(o.y(), p), fmt_num(o.z(), p));
    if (jt.is_end_site) {
      out += ind + "End Site\n" + ind + "{\n" + offset + ind + "}\n";
      return;
    }
    out += ind + (jt.parent < 0 ? "ROOT " : "JOINT ") + jt.name + "\n" + ind + "{\n" + offset;
    out += fmt::format("{}  CHANNELS {}", ind, jt.channels.size());
    for (BvhChannel c : jt.channels) out += std::string(" ") + bvh_channel_name(c);
    out += "\n";
    for (size_t c = 0; c < jt.channels.size(); ++c) column_order.push_back(jt.first_channel + static_cast<int>(c));
    for (int c : children[j]) self(self, c, depth + 1);
    out += ind + "}\n";
  };
  for (int r : roots) write(write, r, 0);
  out += fmt::format("MOTION\nFrames: {}\nFrame Time: {}\n", bvh.num_frames, fmt_num(bvh.frame_time_s, 12));
  std::vector<bool> is_pos(static_cast<size_t>(bvh.num_channels), false);
  for (const auto& j : bvh.joints)
    for (size_t c = 0; c < j.channels.size(); ++c)
      if (static_cast<int>(j.channels[c]) < 3) is_pos[j.first_channel + c] = true;
  for (int f = 0; f < bvh.num_frames; ++f) {
    for (size_t k = 0; k < column_order.size(); ++k) {
      const int col = column_order[k];
      double v = bvh.value(f, col);
      if (is_pos[col]) v *= inv;
      if (k) out += ' ';
      out += fmt_num(v, p);
    }
    out += '\n';
  }
  return out;
}

void write_bvh(const Bvh& bvh, const std::filesystem::path& path, const BvhWriteOptions& options) {
  write_text_file_atomic(path, format_bvh(bvh, options));
}

}  // namespace egocap::annotate
