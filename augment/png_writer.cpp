#include "augment/png_writer.h"

#include <libdeflate.h>

#include <cctype>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <system_error>
#include <algorithm>
#include <bit>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/image_io.h"
#include "core/json_io.h"

namespace egocap::augment {

namespace {

constexpr uint8_t kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};

void put_u32(uint8_t* p, uint32_t v) {
  p[0] = uint8_t(v >> 24), p[1] = uint8_t(v >> 16), p[2] = uint8_t(v >> 8), p[3] = uint8_t(v);
}
uint32_t get_u32(const uint8_t* p) {
  return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | uint32_t(p[3]);
}

// Chunk at p: length, type, data already in place; writes both and the CRC
// (over type and data). Returns the chunk's total size.
size_t finish_chunk(uint8_t* p, const char type[4], size_t length) {
  put_u32(p, static_cast<uint32_t>(length));
  std::memcpy(p + 4, type, 4);
  put_u32(p + 8 + length, libdeflate_crc32(0, p + 4, length + 4));
  return length + 12;
}

struct DecompressorDeleter {
  void operator()(libdeflate_decompressor* d) const { libdeflate_free_decompressor(d); }
};

libdeflate_decompressor* decompressor() {
  thread_local std::unique_ptr<libdeflate_decompressor, DecompressorDeleter> d(libdeflate_alloc_decompressor());
  if (!d) throw std::bad_alloc();
  return d.get();
}

inline uint8_t paeth(int a, int b, int c) {
  const int p = a + b - c;
  const int pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
  return static_cast<uint8_t>(pa <= pb && pa <= pc ? a : (pb <= pc ? b : c));
}

// Reverses one row's filter in place; `prior` is the reconstructed previous
// row (zeros for the first). Returns false for an unknown filter type.
template <int bpp>
bool unfilter_row(int type, uint8_t* r, const uint8_t* prior, size_t n) {
  switch (type) {
    case 0:
      return true;
    case 1:
      for (size_t i = bpp; i < n; ++i) r[i] = uint8_t(r[i] + r[i - bpp]);
      return true;
    case 2:
      for (size_t i = 0; i < n; ++i) r[i] = uint8_t(r[i] + prior[i]);
      return true;
    case 3:
      for (size_t i = 0; i < bpp && i < n; ++i) r[i] = uint8_t(r[i] + (prior[i] >> 1));
      for (size_t i = bpp; i < n; ++i) r[i] = uint8_t(r[i] + ((r[i - bpp] + prior[i]) >> 1));
      return true;
    case 4:
      for (size_t i = 0; i < bpp && i < n; ++i) r[i] = uint8_t(r[i] + prior[i]);
      for (size_t i = bpp; i < n; ++i) r[i] = uint8_t(r[i] + paeth(r[i - bpp], prior[i], prior[i - bpp]));
      return true;
    default:
      return false;
  }
}

// RGB rows straight into BGR: reverses one row's filter (type T) from the
// filtered RGB bytes `src` into `dst` in BGR order; `prior` is the previous
// reconstructed BGR row (zeros for the first). PNG's filters work byte by byte
// with the left pixel, the pixel above and the one above-left, so they commute
// with swapping channels. The left and above-left pixels stay in registers
// (no store-to-load chain through `dst`).
template <int T>
void unfilter_rgb_to_bgr(const uint8_t* src, uint8_t* dst, const uint8_t* prior, int width) {
  int l0 = 0, l1 = 0, l2 = 0, ul0 = 0, ul1 = 0, ul2 = 0;
  for (int x = 0; x < width; ++x, src += 3, dst += 3, prior += 3) {
    const int u0 = prior[0], u1 = prior[1], u2 = prior[2];
    int p0 = 0, p1 = 0, p2 = 0;
    if constexpr (T == 1) p0 = l0, p1 = l1, p2 = l2;
    if constexpr (T == 2) p0 = u0, p1 = u1, p2 = u2;
    if constexpr (T == 3) p0 = (l0 + u0) >> 1, p1 = (l1 + u1) >> 1, p2 = (l2 + u2) >> 1;
    if constexpr (T == 4) p0 = paeth(l0, u0, ul0), p1 = paeth(l1, u1, ul1), p2 = paeth(l2, u2, ul2);
    l0 = static_cast<uint8_t>(src[2] + p0), l1 = static_cast<uint8_t>(src[1] + p1), l2 = static_cast<uint8_t>(src[0] + p2);
    dst[0] = static_cast<uint8_t>(l0), dst[1] = static_cast<uint8_t>(l1), dst[2] = static_cast<uint8_t>(l2);
    if constexpr (T == 4) ul0 = u0, ul1 = u1, ul2 = u2;
  }
}

bool unfilter_rgb_to_bgr(int type, const uint8_t* src, uint8_t* dst, const uint8_t* prior, int width) {
  switch (type) {
    case 0: unfilter_rgb_to_bgr<0>(src, dst, prior, width); return true;
    case 1: unfilter_rgb_to_bgr<1>(src, dst, prior, width); return true;
    case 2: unfilter_rgb_to_bgr<2>(src, dst, prior, width); return true;
    case 3: unfilter_rgb_to_bgr<3>(src, dst, prior, width); return true;
    case 4: unfilter_rgb_to_bgr<4>(src, dst, prior, width); return true;
    default: return false;
  }
}

bool unfilter_row(int bpp, int type, uint8_t* r, const uint8_t* prior, size_t n) {
  switch (bpp) {
    case 1: return unfilter_row<1>(type, r, prior, n);
    case 3: return unfilter_row<3>(type, r, prior, n);
    default: return unfilter_row<4>(type, r, prior, n);
  }
}


// --- RLE deflate: zlib's Z_RLE strategy (what cv::imwrite's PNG defaults use) -----
//
// The stream is cut into blocks of at most kBlockSymbols symbols (zlib's block
// size at memLevel 8); each block is tokenised into literals and runs (a match
// at distance 1 of 3–258 bytes, as zlib's deflate_rle finds them: the longest
// run of the previous byte starting here) and coded with its own dynamic
// Huffman tables (lengths ≤ 15 bits, code-length code ≤ 7 bits).

constexpr int kBlockSymbols = 16383;
constexpr int kLitLenSymbols = 286;  // 0..255 literals, 256 end of block, 257..285 lengths

constexpr uint16_t kLengthBase[29] = {3,  4,  5,  6,  7,  8,  9,  10, 11,  13,  15,  17,  19,  23, 27,
                                      31, 35, 43, 51, 59, 67, 83, 99, 115, 131, 163, 195, 227, 258};
constexpr uint8_t kLengthExtra[29] = {0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0};
constexpr uint8_t kCodeLengthOrder[19] = {16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15};

// Run length L (3..258) → length symbol index 0..28 (symbol 257 + index).
struct LengthTable {
  uint8_t index[259] = {};
  constexpr LengthTable() {
    for (int i = 0; i < 29; ++i)
      for (int l = kLengthBase[i]; l < (i + 1 < 29 ? kLengthBase[i + 1] : 259); ++l) index[l] = static_cast<uint8_t>(i);
  }
};
constexpr LengthTable kLengths;

// Huffman code lengths (≤ max_len) for `n` symbols of the given frequencies:
// a Huffman tree over the used symbols (two-queue construction on the sorted
// frequencies), depths clamped to max_len and the Kraft sum restored by
// lengthening the shortest codes that can give room (miniz's method), lengths
// assigned to the symbols in order of frequency. At least two symbols get a
// code (a complete code: every inflater accepts it).
void huffman_lengths(const uint32_t* freq_in, int n, int max_len, uint8_t* len) {
  uint32_t freq[kLitLenSymbols];
  std::copy(freq_in, freq_in + n, freq);
  int used = 0;
  for (int i = 0; i < n; ++i) used += freq[i] != 0;
  for (int i = 0; used < 2 && i < n; ++i)
    if (!freq[i]) freq[i] = 1, ++used;
  int sym[kLitLenSymbols];
  int m = 0;
  for (int i = 0; i < n; ++i)
    if (freq[i]) sym[m++] = i;
  std::stable_sort(sym, sym + m, [&](int a, int b) { return freq[a] < freq[b]; });
  uint64_t w[2 * kLitLenSymbols];
  int parent[2 * kLitLenSymbols], depth[2 * kLitLenSymbols];
  for (int i = 0; i < m; ++i) w[i] = freq[sym[i]];
  int leaf = 0, inner = m, next = m;
  auto take = [&]() {
    if (leaf < m && (inner >= next || w[leaf] <= w[inner])) return leaf++;
    return inner++;
  };
  for (int k = 0; k < m - 1; ++k) {
    const int a = take(), b = take();
    w[next] = w[a] + w[b];
    parent[a] = parent[b] = next++;
  }
  depth[next - 1] = 0;
  for (int i = next - 2; i >= 0; --i) depth[i] = depth[parent[i]] + 1;  // a parent comes after its children
  int count[16] = {};
  for (int i = 0; i < m; ++i) ++count[std::min(depth[i], max_len)];
  uint32_t total = 0;
  for (int l = 1; l <= max_len; ++l) total += static_cast<uint32_t>(count[l]) << (max_len - l);
  while (total != (1u << max_len)) {  // clamping only ever over-fills
    --count[max_len];
    for (int l = max_len - 1; l > 0; --l)
      if (count[l]) {
        --count[l], count[l + 1] += 2;
        break;
      }
    --total;
  }
  std::fill(len, len + n, uint8_t{0});
  int j = 0;  // least frequent first: longest codes
  for (int l = max_len; l > 0; --l)
    for (int c = count[l]; c > 0; --c) len[sym[j++]] = static_cast<uint8_t>(l);
}

// Canonical codes of the lengths, bit-reversed for an LSB-first bit writer.
void canonical_codes(const uint8_t* len, int n, uint16_t* code) {
  int count[16] = {};
  for (int i = 0; i < n; ++i) ++count[len[i]];
  count[0] = 0;
  int next[16] = {};
  for (int l = 1, c = 0; l < 16; ++l) next[l] = c = (c + count[l - 1]) << 1;
  for (int i = 0; i < n; ++i) {
    if (!len[i]) continue;
    uint32_t c = static_cast<uint32_t>(next[len[i]]++), r = 0;
    for (int b = 0; b < len[i]; ++b) r = (r << 1) | ((c >> b) & 1u);
    code[i] = static_cast<uint16_t>(r);
  }
}

struct BitWriter {
  uint8_t* out;
  uint64_t buf = 0;
  int n = 0;
  // at most 56 bits per call; writes 8 bytes at `out` (the buffer has slack)
  void put(uint64_t bits, int count) {
    buf |= bits << n;
    n += count;
    std::memcpy(out, &buf, 8);  // little-endian byte order: PNG's deflate bit order
    out += n >> 3;
    buf >>= n & ~7;
    n &= 7;
  }
  void align() {
    if (n) put(0, 8 - n);
  }
};
static_assert(std::endian::native == std::endian::little, "BitWriter stores the bit buffer little-endian");

// One block: tokens are literals (< 256) or runs (256 + length).
void write_block(BitWriter& bw, const uint16_t* tok, int ntok, const uint32_t* litlen_freq, bool final) {
  uint8_t ll_len[kLitLenSymbols], d_len[2] = {1, 1};  // distance codes 0 (distance 1) and 1, one bit each
  huffman_lengths(litlen_freq, kLitLenSymbols, 15, ll_len);
  int hlit = kLitLenSymbols;
  while (hlit > 257 && !ll_len[hlit - 1]) --hlit;
  // code-length sequence of ll_len[0..hlit) ++ d_len, run-length coded (16: repeat previous 3–6, 17: zeros 3–10, 18: zeros 11–138)
  uint8_t lens[kLitLenSymbols + 2];
  std::copy(ll_len, ll_len + hlit, lens);
  lens[hlit] = d_len[0], lens[hlit + 1] = d_len[1];
  const int nlens = hlit + 2;
  uint8_t cl_sym[kLitLenSymbols + 2], cl_extra[kLitLenSymbols + 2];
  int ncl = 0;
  uint32_t cl_freq[19] = {};
  for (int i = 0; i < nlens;) {
    const uint8_t v = lens[i];
    int r = 1;
    while (i + r < nlens && lens[i + r] == v) ++r;
    int left = r;
    if (v == 0) {
      while (left >= 11) {
        const int k = std::min(left, 138);
        cl_sym[ncl] = 18, cl_extra[ncl++] = static_cast<uint8_t>(k - 11), left -= k;
      }
      if (left >= 3) cl_sym[ncl] = 17, cl_extra[ncl++] = static_cast<uint8_t>(left - 3), left = 0;
    } else {
      cl_sym[ncl] = v, cl_extra[ncl++] = 0, --left;
      while (left >= 3) {
        const int k = std::min(left, 6);
        cl_sym[ncl] = 16, cl_extra[ncl++] = static_cast<uint8_t>(k - 3), left -= k;
      }
    }
    for (; left > 0; --left) cl_sym[ncl] = v, cl_extra[ncl++] = 0;
    i += r;
  }
  for (int i = 0; i < ncl; ++i) ++cl_freq[cl_sym[i]];
  uint8_t cl_len[19];
  uint16_t cl_code[19] = {};
  huffman_lengths(cl_freq, 19, 7, cl_len);
  canonical_codes(cl_len, 19, cl_code);
  int hclen = 19;
  while (hclen > 4 && !cl_len[kCodeLengthOrder[hclen - 1]]) --hclen;
  bw.put(final ? 1 : 0, 1);
  bw.put(2, 2);  // dynamic Huffman
  bw.put(static_cast<uint64_t>(hlit - 257), 5);
  bw.put(1, 5);  // two distance codes
  bw.put(static_cast<uint64_t>(hclen - 4), 4);
  for (int i = 0; i < hclen; ++i) bw.put(cl_len[kCodeLengthOrder[i]], 3);
  static constexpr int kExtraBits[19] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 3, 7};
  for (int i = 0; i < ncl; ++i) {
    const int s = cl_sym[i];
    bw.put(cl_code[s], cl_len[s]);
    if (kExtraBits[s]) bw.put(cl_extra[i], kExtraBits[s]);
  }
  // one table entry per token value: literal code, or length code + extra bits + distance code 0
  uint16_t ll_code[kLitLenSymbols] = {};
  canonical_codes(ll_len, kLitLenSymbols, ll_code);
  uint16_t d_code[2] = {};
  canonical_codes(d_len, 2, d_code);
  uint32_t bits[256 + 259];
  uint8_t nbits[256 + 259];
  for (int v = 0; v < 256; ++v) bits[v] = ll_code[v], nbits[v] = ll_len[v];
  for (int l = 3; l <= 258; ++l) {
    const int k = kLengths.index[l], s = 257 + k;
    const int e = kLengthExtra[k];
    bits[256 + l] = ll_code[s] | static_cast<uint32_t>(l - kLengthBase[k]) << ll_len[s] |
                    static_cast<uint32_t>(d_code[0]) << (ll_len[s] + e);
    nbits[256 + l] = static_cast<uint8_t>(ll_len[s] + e + d_len[0]);
  }
  // two tokens (≤ 2 · (15 + 5 + 1) bits) per flush of the bit buffer
  int i = 0;
  for (; i + 2 <= ntok; i += 2) {
    const int n0 = nbits[tok[i]];
    bw.put(bits[tok[i]] | static_cast<uint64_t>(bits[tok[i + 1]]) << n0, n0 + nbits[tok[i + 1]]);
  }
  if (i < ntok) bw.put(bits[tok[i]], nbits[tok[i]]);
  bw.put(ll_code[256], ll_len[256]);
}

// zlib stream of `data` (RLE tokens, dynamic Huffman blocks) into `out`, which
// has room for rle_deflate_bound(n) bytes; returns the size written.
// (a literal code is at most 15 bits, a run at most 21 bits for ≥ 3 bytes: < 2 bytes per input byte)
size_t rle_deflate_bound(size_t n) { return 2 * n + 512 * (n / kBlockSymbols + 1) + 64; }

// Length of the run of `c` starting at data[i] (≤ 258, ≤ n − i).
inline size_t run_length(const uint8_t* data, size_t i, size_t n, uint8_t c) {
  const size_t end = std::min(n, i + 258);
  size_t j = i;
  const uint64_t cc = 0x0101010101010101ull * c;
  for (; j + 8 <= end; j += 8) {  // eight bytes at a time
    uint64_t w;
    std::memcpy(&w, data + j, 8);
    if (const uint64_t d = w ^ cc) return j + (static_cast<size_t>(std::countr_zero(d)) >> 3) - i;  // little-endian
  }
  while (j < end && data[j] == c) ++j;
  return j - i;
}

#if defined(__SSE2__)
// Bit k set when a run of ≥ 3 bytes equal to data[i + k − 1] starts at i + k
// (data[i+k−1] = data[i+k] = data[i+k+1] = data[i+k+2]); needs 1 ≤ i, i + 18 ≤ n.
inline uint32_t run_starts16(const uint8_t* data, size_t i) {
  const __m128i l0 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(data + i - 1));
  const __m128i l1 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(data + i));
  const __m128i l2 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(data + i + 1));
  const __m128i l3 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(data + i + 2));
  const __m128i e = _mm_and_si128(_mm_and_si128(_mm_cmpeq_epi8(l0, l1), _mm_cmpeq_epi8(l1, l2)), _mm_cmpeq_epi8(l2, l3));
  return static_cast<uint32_t>(_mm_movemask_epi8(e));
}
#endif

size_t rle_zlib_compress(const uint8_t* data, size_t n, uint8_t* out) {
  out[0] = 0x78, out[1] = 0x01;  // deflate, 32 KiB window, "fastest" level (as zlib writes level 1)
  BitWriter bw{out + 2};
  thread_local std::vector<uint16_t> tok_buffer(kBlockSymbols);
  uint16_t* const tok = tok_buffer.data();
  size_t i = 0;
  do {
    // four interleaved histograms of the literals (no store-to-load chain when a byte value repeats)
    uint32_t lit[4][256] = {};
    uint32_t freq[kLitLenSymbols] = {};
    int ntok = 0;
    auto literal = [&](uint8_t c) {
      lit[ntok & 3][c]++;
      tok[ntok++] = c;
    };
    auto run = [&](size_t r) {
      tok[ntok++] = static_cast<uint16_t>(256 + r);
      ++freq[257 + kLengths.index[r]];
    };
    while (i < n && ntok < kBlockSymbols) {
#if defined(__SSE2__)
      if (i >= 1 && i + 18 <= n && ntok + 16 <= kBlockSymbols) {
        const uint32_t m = run_starts16(data, i);
        const int k = m ? std::countr_zero(m) : 16;
        for (int q = 0; q < k; ++q) literal(data[i + q]);
        i += static_cast<size_t>(k);
        if (m) {
          const size_t r = run_length(data, i, n, data[i - 1]);  // ≥ 3
          run(r);
          i += r;
        }
        continue;
      }
#endif
      const uint8_t c = data[i];
      if (i > 0 && c == data[i - 1]) {
        const size_t r = run_length(data, i, n, c);
        if (r >= 3) {
          run(r);
          i += r;
          continue;
        }
      }
      literal(c);
      ++i;
    }
    for (int v = 0; v < 256; ++v) freq[v] = lit[0][v] + lit[1][v] + lit[2][v] + lit[3][v];
    freq[256] = 1;
    write_block(bw, tok, ntok, freq, i >= n);
  } while (i < n);
  bw.align();
  uint8_t* p = bw.out;
  put_u32(p, libdeflate_adler32(1, data, n));
  return static_cast<size_t>(p + 4 - out);
}

}  // namespace

void encode_png_fast(const cv::Mat& bgr, std::vector<uint8_t>& bytes) {
  if (bgr.empty() || bgr.type() != CV_8UC3)
    throw_input_error("png", "expected a non-empty 8-bit BGR image, got type {} ({}x{})", bgr.type(), bgr.cols,
                      bgr.rows);
  const int W = bgr.cols, H = bgr.rows;
  const size_t stride = 1 + 3 * static_cast<size_t>(W);
  // The filtered scanlines: type byte 1 (Sub), then RGB differences to the pixel on the left.
  thread_local std::vector<uint8_t> rows, rgb, buffer;
  rows.resize(stride * static_cast<size_t>(H));
  rgb.resize(3 * static_cast<size_t>(W));
  const int n = 3 * W;
  for (int y = 0; y < H; ++y) {
    // BGR → RGB (OpenCV's SIMD swap), then the Sub differences (a plain, vectorisable loop)
    cv::Mat rgb_row(1, W, CV_8UC3, rgb.data());
    cv::cvtColor(bgr.row(y), rgb_row, cv::COLOR_BGR2RGB);
    const uint8_t* s = rgb.data();
    uint8_t* o = rows.data() + stride * static_cast<size_t>(y);
    o[0] = 1;
    o[1] = s[0], o[2] = s[1], o[3] = s[2];
    uint8_t* d = o + 1;
    for (int i = 3; i < n; ++i) d[i] = uint8_t(s[i] - s[i - 3]);
  }
  const size_t bound = rle_deflate_bound(rows.size());
  if (buffer.size() < 8 + 25 + 12 + bound + 12 + 8) buffer.resize(8 + 25 + 12 + bound + 12 + 8);
  uint8_t* p = buffer.data();
  std::memcpy(p, kSignature, 8);
  size_t at = 8;
  uint8_t* ihdr = p + at + 8;
  put_u32(ihdr, static_cast<uint32_t>(W));
  put_u32(ihdr + 4, static_cast<uint32_t>(H));
  ihdr[8] = 8, ihdr[9] = 2, ihdr[10] = 0, ihdr[11] = 0, ihdr[12] = 0;  // 8-bit RGB, deflate, adaptive, no interlace
  at += finish_chunk(p + at, "IHDR", 13);
  const size_t z = rle_zlib_compress(rows.data(), rows.size(), p + at + 8);
  at += finish_chunk(p + at, "IDAT", z);
  at += finish_chunk(p + at, "IEND", 0);
  bytes.assign(p, p + at);
}

bool decode_png_fast(const uint8_t* data, size_t size, cv::Mat& out, const std::string& where) {
  if (size < 8 + 25 || std::memcmp(data, kSignature, 8) != 0) return false;
  if (get_u32(data + 8) != 13 || std::memcmp(data + 12, "IHDR", 4) != 0) return false;
  const uint8_t* h = data + 16;
  const uint32_t W = get_u32(h), H = get_u32(h + 4);
  const int depth = h[8], colour = h[9];
  if (depth != 8 || h[10] != 0 || h[11] != 0 || h[12] != 0) return false;  // 8-bit, non-interlaced only
  int channels = 0;
  if (colour == 0) channels = 1;
  else if (colour == 2) channels = 3;
  else if (colour == 6) channels = 4;
  else return false;  // palette, grey+alpha: cv::imread's conversions
  if (W == 0 || H == 0 || W > (1u << 15) || H > (1u << 15)) return false;
  thread_local std::vector<uint8_t> idat;
  idat.clear();
  size_t at = 8;
  bool ended = false;
  while (!ended) {
    if (at + 12 > size) throw_input_error(where, "truncated PNG (chunk header past the end of the file)");
    const uint32_t len = get_u32(data + at);
    if (len > size - at - 12) throw_input_error(where, "truncated PNG (chunk of {} bytes past the end)", len);
    const uint8_t* type = data + at + 4;
    if (libdeflate_crc32(0, type, len + 4) != get_u32(data + at + 8 + len))
      throw_input_error(where, "corrupt PNG (CRC mismatch in a '{:.4s}' chunk)", reinterpret_cast<const char*>(type));
    if (!std::memcmp(type, "IDAT", 4)) {
      idat.insert(idat.end(), type + 4, type + 4 + len);
    } else if (!std::memcmp(type, "IEND", 4)) {
      ended = true;
    } else if (!std::memcmp(type, "tRNS", 4)) {
      return false;  // cv::imread turns a tRNS key colour into an alpha channel
    } else if (!(type[0] & 0x20) && std::memcmp(type, "IHDR", 4) && std::memcmp(type, "PLTE", 4)) {
      return false;  // an unknown critical chunk
    }
    at += 12 + len;
  }
  const size_t stride = 1 + static_cast<size_t>(W) * channels;
  thread_local std::vector<uint8_t> raw, zeros;
  raw.resize(stride * H);
  size_t actual = 0;
  if (libdeflate_zlib_decompress(decompressor(), idat.data(), idat.size(), raw.data(), raw.size(), &actual) !=
          LIBDEFLATE_SUCCESS ||
      actual != raw.size())
    throw_input_error(where, "corrupt or truncated PNG (the image data does not inflate to {}x{} pixels)", W, H);
  zeros.assign(stride, 0);
  if (channels == 3) {  // the common case: unfiltered straight into BGR (one pass)
    out.create(static_cast<int>(H), static_cast<int>(W), CV_8UC3);
    for (uint32_t y = 0; y < H; ++y) {
      const uint8_t* r = raw.data() + stride * y;
      const uint8_t* prior = y ? out.ptr<uint8_t>(static_cast<int>(y) - 1) : zeros.data();
      if (!unfilter_rgb_to_bgr(r[0], r + 1, out.ptr<uint8_t>(static_cast<int>(y)), prior, static_cast<int>(W)))
        throw_input_error(where, "corrupt PNG (row {} has filter type {})", y, r[0]);
    }
    return true;
  }
  const size_t n = stride - 1;
  for (uint32_t y = 0; y < H; ++y) {
    uint8_t* r = raw.data() + stride * y;
    const uint8_t* prior = y ? r - stride + 1 : zeros.data();
    if (!unfilter_row(channels, r[0], r + 1, prior, n))
      throw_input_error(where, "corrupt PNG (row {} has filter type {})", y, r[0]);
  }
  out.create(static_cast<int>(H), static_cast<int>(W), CV_8UC(channels));
  // View of the unfiltered rows (each after its filter byte) in the file's channel order.
  const cv::Mat rows(static_cast<int>(H), static_cast<int>(W), CV_8UC(channels), raw.data() + 1, stride);
  if (channels == 3)
    cv::cvtColor(rows, out, cv::COLOR_RGB2BGR);
  else if (channels == 4)
    cv::cvtColor(rows, out, cv::COLOR_RGBA2BGRA);
  else
    rows.copyTo(out);
  return true;
}

cv::Mat read_image_fast(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext != ".png") return read_image(path);
  thread_local std::vector<uint8_t> bytes;
  {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) return read_image(path);  // its message names the problem
    std::fseek(f, 0, SEEK_END);
    const long n = std::ftell(f);
    std::fseek(f, 0, SEEK_SET);
    bytes.resize(n > 0 ? static_cast<size_t>(n) : 0);
    const size_t got = bytes.empty() ? 0 : std::fread(bytes.data(), 1, bytes.size(), f);
    std::fclose(f);
    if (n <= 0 || got != bytes.size()) return read_image(path);
  }
  cv::Mat image;
  if (decode_png_fast(bytes.data(), bytes.size(), image, path.string())) return image;
  return read_image(path);
}

void write_png_fast(const std::filesystem::path& path, const cv::Mat& bgr) {
  thread_local std::vector<uint8_t> bytes;
  encode_png_fast(bgr, bytes);
  write_file_atomic(path, bytes.data(), bytes.size());
}

void write_sample_image(const std::filesystem::path& path, const cv::Mat& bgr) {
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".png" && bgr.type() == CV_8UC3) {
    write_png_fast(path, bgr);
    return;
  }
  ImageWriteOptions w;
  w.png_compression = 1;
  w.jpeg_quality = 95;
  write_image(path, bgr, w);
}

}  // namespace egocap::augment
