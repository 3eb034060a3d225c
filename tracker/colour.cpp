#include "tracker/colour.h"

#include <algorithm>
#include <cmath>

namespace egocap::tracker {

Hsv rgb_to_hsv(const Vec3& rgb) {
  const double r = std::clamp(rgb.x(), 0.0, 1.0), g = std::clamp(rgb.y(), 0.0, 1.0),
               b = std::clamp(rgb.z(), 0.0, 1.0);
  const double mx = std::max({r, g, b}), mn = std::min({r, g, b});
  const double chroma = mx - mn;
  Hsv out;
  out.v = mx;
  out.s = mx > 0.0 ? chroma / mx : 0.0;
  if (chroma > 0.0) {
    double h;
    if (mx == r)
      h = (g - b) / chroma;
    else if (mx == g)
      h = 2.0 + (b - r) / chroma;
    else
      h = 4.0 + (r - g) / chroma;
    h /= 6.0;
    out.h = h < 0.0 ? h + 1.0 : h;
  }
  return out;
}

double smooth_step(double x) {
  const double y = 1.0 - x;
  return 1.0 - (y * y) * (y * y) * (8.0 * x + 2.0);
}

double colour_dissimilarity(const Hsv& m, const Hsv& i) {
  const double dh_raw = std::abs(m.h - i.h);
  const double dh = std::min(dh_raw, 1.0 - dh_raw);
  const double d_s = std::min(1.0, (dh / kHueSpan) * (dh / kHueSpan));
  const double dv = m.v - i.v;
  const double d_d = 2.0 * dv * dv;
  const double d_g = std::abs(dv) + std::abs(m.s - i.s);
  const double w_s = std::sqrt(m.s), w_d = std::max(0.0, 0.5 - m.v), w_g = std::max(0.0, 0.5 - m.s);
  const double z = w_s + w_d + w_g;  // > 0: w_s = 0 means m.s = 0, so w_g = 0.5
  const double x = (w_s * d_s + w_d * d_d + w_g * d_g) / z;
  return smooth_step(std::clamp(x, 0.0, 1.0));
}

}  // namespace egocap::tracker
