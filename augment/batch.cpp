#include "augment/batch.h"

#if defined(__GLIBC__)
#include <malloc.h>
#endif
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <exception>
#include <functional>
#include <map>
#include <mutex>
#include <thread>

#include <fmt/format.h>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "core/png_codec.h"
#include "core/error.h"
#include "core/frame_source.h"
#include "core/image_io.h"
#include "core/progress.h"
#include "storage/recent_frames.h"

namespace egocap::augment {

namespace fs = std::filesystem;
using nlohmann::json;

void BatchOptions::validate() const {
  if (db.empty()) throw_input_error("--db", "a database file is required");
  if (out_dir.empty()) throw_input_error("--out", "an output folder is required");
  if (per_frame < 1 || per_frame > 10000) throw_input_error("--per-frame", "must be in [1, 10000], got {}", per_frame);
  if (format != "png" && format != "jpg") throw_input_error("--format", "expected png or jpg, got '{}'", format);
  if (seed >= (uint64_t{1} << 53)) throw_input_error("--seed", "must be < 2^53 (exact in JSON), got {}", seed);
  if (threads < 0 || threads > 1024) throw_input_error("--threads", "must be in [0, 1024], got {}", threads);
  if (chunk_images < 1) throw_input_error("chunk_images", "must be >= 1, got {}", chunk_images);
  if (procedural_per_kind < 1 || procedural_per_kind > 1000)
    throw_input_error("procedural_per_kind", "must be in [1, 1000], got {}", procedural_per_kind);
  settings.validate("augment settings");
  draw.validate("augment draw options");
}

std::string BatchSummary::brief() const {
  const double cpu = decode_s + prepare_s + render_s + encode_s;
  auto pct = [&](double v) { return cpu > 0 ? 100.0 * v / cpu : 0.0; };
  return fmt::format(
      "{} samples from {} images in {:.2f} s ({:.1f} samples/s){}{}; worker time: decode {:.0f} %, "
      "key+decompose {:.0f} %, render {:.0f} %, encode+write {:.0f} %; store writes {:.2f} s",
      samples_written, images_rendered, wall_s, wall_s > 0 ? samples_written / wall_s : 0.0,
      images_before ? fmt::format(", resumed after {} images", images_before) : "",
      images_skipped ? fmt::format(", {} images skipped", images_skipped) : "", pct(decode_s), pct(prepare_s),
      pct(render_s), pct(encode_s), db_s);
}

namespace {

/// The output folder exists (made if missing) and takes a new file: checked
/// before the job starts, so that a read-only or unwritable folder is one
/// clear error instead of a failure after the first chunk's rendering.
void require_writable_folder(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw JobError(fmt::format("{}: cannot create the output folder: {}", dir.string(), ec.message()));
  const fs::path probe = dir / fmt::format(".egocap-write-check-{}.tmp", ::getpid());
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0)
    throw JobError(fmt::format("{}: cannot write to the output folder: {}", dir.string(), std::strerror(errno)));
  ::close(fd);
  ::unlink(probe.c_str());
}

struct ImageTask {
  std::string session, sequence, camera, image_camera;
  int64_t frame_index = 0;
  storage::FrameId frame;
  storage::CameraId camera_id;
  storage::CameraId image_camera_id;  ///< the camera whose image this is (the source of a mirrored view)
  fs::path image;
  storage::ImageStatus status = storage::ImageStatus::kOk;
  bool decoded_before = false;        ///< a stage already recorded that the image decodes (its size)
  bool flip = false;
  fs::path garment_mask;
  Keypoints labels{};
};

struct TaskResult {
  std::vector<storage::SampleRow> rows;  ///< the samples written (all of them unless `failure`)
  bool skipped = false;                  ///< bad input: no samples, counted and warned about
  std::string message;
  /// What decoding the source image found, to record in the store (empty when
  /// the image was not decoded, or decoded and already recorded).
  std::optional<storage::ImageCheckRow> image_check;
  std::exception_ptr failure;            ///< the job failed on this image (a write error: a full disk)
};

struct Timers {
  double decode = 0, prepare = 0, render = 0, encode = 0;
};

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

std::vector<ImageTask> list_tasks(const storage::Store& store, const BatchOptions& o) {
  std::vector<ImageTask> tasks;
  std::map<std::string, fs::path> roots;
  storage::Label2dReader reader = store.read_labels_2d(o.query);
  storage::LabeledImage img;
  while (reader.next_image(img)) {
    const storage::Label2dRecord& r = img.first;
    ImageTask t;
    t.session = r.session, t.sequence = r.sequence, t.camera = r.camera_name, t.image_camera = r.image_camera_name;
    t.frame_index = r.frame_index, t.frame = r.frame, t.camera_id = r.camera, t.status = r.image_status;
    t.image_camera_id = r.image_camera;
    t.decoded_before = r.image_width_px > 0;
    t.flip = r.image_camera_name != r.camera_name;
    auto it = roots.find(r.session);
    if (it == roots.end()) {
      const auto id = store.find_session(r.session);
      fs::path root = id ? fs::path(store.get_session(*id).root_path) : fs::path();
      it = roots.emplace(r.session, root.empty() ? fs::path() : fs::absolute(root)).first;
    }
    if (!r.image_path.empty()) t.image = it->second / r.image_path;
    if (o.use_truth_masks) {
      const fs::path m = it->second / "truth" / r.sequence / ("garment_" + r.image_camera_name) /
                         fmt::format("{:06d}.png", r.frame_index);
      std::error_code ec;
      if (fs::is_regular_file(m, ec)) t.garment_mask = m;
    }
    for (const storage::Label2dRecord& l : img.labels) {
      const int i = static_cast<int>(l.label);
      if (i < 0 || i >= kNumLabels) continue;
      t.labels[i] = {l.uv_px.x(), l.uv_px.y(), l.visibility};
    }
    tasks.push_back(std::move(t));
  }
  return tasks;
}

/// The source of a sample from its decoded image: 8-bit BGR, with its garment mask.
SourceFrame source_from_image(cv::Mat image, const SampleSource& s, const std::string& where) {
  SourceFrame f;
  f.image = std::move(image);
  if (f.image.depth() != CV_8U) throw_input_error(s.image, "expected an 8-bit image for augmentation");
  if (f.image.channels() == 1) cv::cvtColor(f.image, f.image, cv::COLOR_GRAY2BGR);
  if (f.image.channels() == 4) cv::cvtColor(f.image, f.image, cv::COLOR_BGRA2BGR);
  f.flip_source = s.flip;
  f.flip_after_prepare = s.flip_after_prepare;
  if (!s.garment_mask.empty()) {
    f.garment_mask = read_image_fast(s.garment_mask);
    if (f.garment_mask.type() != CV_8U || f.garment_mask.size() != f.image.size())
      throw_input_error(s.garment_mask, "{}: garment mask must be 8-bit single-channel {}x{}", where,
                        f.image.cols, f.image.rows);
    f.skin_ids = s.skin_ids;
  }
  return f;
}

SourceFrame load_source(const SampleSource& s, const std::string& where) {
  return source_from_image(read_frame(s.image), s, where);
}

std::vector<storage::SampleLabel> to_rows(const Keypoints& k) {
  std::vector<storage::SampleLabel> out;
  out.reserve(kNumLabels);
  for (int i = 0; i < kNumLabels; ++i)
    out.push_back({static_cast<Label>(i), Vec2(k[i].x_px, k[i].y_px), k[i].visibility});
  return out;
}

/// A claimed task's source image: decoded already (a video frame, or an image
/// the task before decoded), or to be read by the worker (a still).
struct DecodedSource {
  int64_t index = -1;            ///< the task; -1: no task left
  /// 2: tasks `index` and `index + 1` are a camera's own view and the
  /// mirrored view made from the same image, claimed together: one decode,
  /// one preparation (SampleSource::flip_after_prepare).
  int count = 1;
  cv::Mat image;                 ///< decoded, when `decoded`
  std::exception_ptr error;      ///< the decode failed (rethrown by read())
  bool decoded = false;
  cv::Mat read(const fs::path& stored) const {  // (the pair's two tasks share one image)
    if (error) std::rethrow_exception(error);
    return decoded ? image : read_frame(stored);
  }
};

/// The job's one reader per video, shared by the workers. A task is claimed
/// and its video frame decoded under one lock, so every video is read in
/// frame order, each frame once: per-worker readers decoded every frame once
/// per worker, and where one worker took a frame's own view and then its
/// mirrored view (the same frame again) the second read was a seek back to the
/// key frame. A camera's own view and the mirrored view made from it share
/// one decode (storage::RecentFrameReader), stills too when their tasks are
/// next to each other; other stills decode on the worker, in parallel.
class SharedDecoder {
 public:
  DecodedSource claim_and_decode(const std::vector<ImageTask>& tasks, int64_t& next, int64_t end) {
    std::lock_guard lock(mutex_);
    DecodedSource out;
    if (next >= end) return out;
    out.index = next++;
    const ImageTask& task = tasks[static_cast<size_t>(out.index)];
    // a task without a usable image fails on the worker, as before, without a read
    if (task.status != storage::ImageStatus::kOk || task.image.empty()) return out;
    if (next < end) {
      const ImageTask& after = tasks[static_cast<size_t>(next)];
      if (after.image == task.image && after.flip != task.flip && after.status == storage::ImageStatus::kOk)
        out.count = 2, ++next;
    }
    try {  // nothing may escape: the worker rethrows it inside its task's handler
      // Video frames decode here, in order; a still only when the next task
      // wants it too (a pair's still decodes on its worker, in parallel).
      const bool shared = frames_.holds(task.image) || parse_frame_path(task.image).video_frame ||
                          (next < end && tasks[static_cast<size_t>(next)].image == task.image);
      if (shared) out.image = frames_.read(task.image), out.decoded = true;
    } catch (...) {
      out.error = std::current_exception();
    }
    return out;
  }
  /// No further task is handed out (a failed write).
  void stop(int64_t& next, int64_t end) {
    std::lock_guard lock(mutex_);
    next = end;
  }

 private:
  std::mutex mutex_;
  storage::RecentFrameReader frames_;
};

}  // namespace

void render_document(const SampleDocument& doc, cv::Mat& image, Keypoints& labels) {
  SourceFrame src = load_source(doc.source, "sample " + doc.params.sample_key);
  // labels of the source are not stored in the document: render pixels only here
  PreparedFrame frame;
  prepare_frame(src, doc.settings, frame, doc.source.image);
  const cv::Mat canvas =
      load_background(doc.params.background, canvas_side_for(doc.settings.output.width, doc.settings.output.height));
  RenderBuffers buffers;
  render_sample(frame, doc.params, canvas, doc.settings, buffers, image, labels);
}

cv::Mat sample_body_mask(const SampleDocument& doc) {
  SourceFrame src = load_source(doc.source, "sample " + doc.params.sample_key);
  PreparedFrame frame;
  prepare_frame(src, doc.settings, frame, doc.source.image);
  cv::Mat hard, hard3, moved, mask;
  cv::compare(frame.matte.alpha, 0.5, hard, cv::CMP_GE);  // 0 / 255
  cv::merge(std::vector<cv::Mat>{hard, hard, hard}, hard3);  // apply_jitter moves BGR images
  apply_jitter(hard3, doc.params.geometry, moved);
  cv::extractChannel(moved, mask, 0);
  cv::compare(mask, 128, mask, cv::CMP_GE);
  return mask / 255;
}

void rerender_sample(const fs::path& db, storage::SampleId id, const fs::path& out) {
  storage::OpenOptions oo;
  oo.read_only = true;
  storage::Store store = storage::Store::open(db, oo);
  storage::SampleRow row;
  try {
    row = store.get_sample(id);
  } catch (const InputError&) {
    throw;
  }
  const std::string where = fmt::format("{}: samples row {}", db.string(), id.value);
  const SampleDocument doc = SampleDocument::from_json(row.params, where);
  cv::Mat image;
  Keypoints labels;
  render_document(doc, image, labels);
  if (!out.parent_path().empty()) fs::create_directories(out.parent_path());
  write_image_fast(out, image);
}

void tune_allocator_for_batch() {
#if defined(__GLIBC__)
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
#endif
}

BatchSummary run_batch(const BatchOptions& o) {
  o.validate();
  const auto t_start = std::chrono::steady_clock::now();
  storage::Store store = storage::Store::open(o.db);
  BatchSummary summary;

  const int side = canvas_side_for(o.settings.output.width, o.settings.output.height);
  const BackgroundLibrary library = o.backgrounds ? BackgroundLibrary::from_folder(*o.backgrounds, side)
                                                  : BackgroundLibrary::procedural(o.procedural_per_kind, o.seed, side);
  std::vector<ImageTask> tasks = list_tasks(store, o);
  const auto whole_tasks = static_cast<int64_t>(tasks.size());
  if (o.shard) {  // the shard's frames only; the order stays the whole job's
    std::map<std::pair<std::string, std::string>, storage::FrameRange> ranges;
    std::erase_if(tasks, [&](const ImageTask& t) {
      auto it = ranges.find({t.session, t.sequence});
      if (it == ranges.end()) {
        storage::FrameRange r;
        if (const auto sid = store.find_session(t.session))
          if (const auto qid = store.find_sequence(*sid, t.sequence)) r = o.shard->range_of(*qid);
        it = ranges.emplace(std::make_pair(t.session, t.sequence), r).first;
      }
      return !it->second.contains(t.frame_index);
    });
  }
  summary.images_total = static_cast<int64_t>(tasks.size());

  const fs::path out_abs = fs::absolute(o.out_dir);
  const std::string whole_job =
      o.job_name.empty() ? fmt::format("augment seed={} out={}", o.seed, out_abs.string()) : o.job_name;
  const std::string job_name = o.shard ? o.shard->job_name(whole_job) : whole_job;
  json query = json::object();
  if (o.query.session) query["session"] = *o.query.session;
  if (o.query.camera) query["camera"] = *o.query.camera;
  if (o.query.sequence) query["sequence"] = *o.query.sequence;
  if (o.query.split) query["split"] = storage::to_string(*o.query.split);
  query["include_mirrored"] = o.query.include_mirrored;
  const json job_params = {{"stage", "augment"},    {"seed", o.seed},          {"per_frame", o.per_frame},
                           {"format", o.format},     {"out_dir", out_abs.string()},
                           {"backgrounds", library.describe()},
                           {"settings", o.settings.to_json()}, {"draw", o.draw.to_json()},
                           {"query", query},         {"use_truth_masks", o.use_truth_masks}};
  if (const auto existing = store.find_job(job_name);
      !existing || store.get_job(*existing).status != storage::JobStatus::kDone)
    require_writable_folder(out_abs);
  const storage::JobResume job = store.begin_or_resume_job(
      job_name, o.shard ? o.shard->job_params(job_params, whole_job, {}, whole_tasks) : job_params);
  summary.resumed = job.resumed;
  summary.images_before = std::min<int64_t>(job.cursor, summary.images_total);
  if (job.status == storage::JobStatus::kDone) {
    summary.finished = true;
    summary.wall_s = seconds_since(t_start);
    return summary;
  }
  fs::create_directories(out_abs);

  int64_t end = summary.images_total;
  if (o.max_images >= 0) end = std::min(end, summary.images_before + o.max_images);
  const int n_threads = o.threads > 0 ? o.threads : std::max(1u, std::thread::hardware_concurrency());
  const int saved_cv_threads = cv::getNumThreads();
  cv::setNumThreads(1);  // parallelism is ours: one sample pipeline per worker
  struct RestoreThreads {
    int n;
    ~RestoreThreads() { cv::setNumThreads(n); }
  } restore{saved_cv_threads};

  Progress progress("augment", end - summary.images_before, "images", o.quiet);
  SharedDecoder decoder;
  std::mutex timer_mutex;
  Timers totals;

  // Chunks of `chunk_images` images commit in one transaction each, in order,
  // on this thread, while the workers go on with the next images (a barrier
  // per chunk left a core idle for each chunk's last image: ~8 % of a short
  // job). A chunk's results are freed once committed.
  struct Chunk {
    int64_t begin = 0, end = 0;
    std::vector<TaskResult> results;
    int64_t pending = 0;  ///< its tasks not yet finished; guarded by chunk_mutex
  };
  const int64_t first = summary.images_before;
  const int64_t chunk_size = o.chunk_images;
  std::vector<Chunk> chunks(static_cast<size_t>((end - first + chunk_size - 1) / chunk_size));
  for (size_t c = 0; c < chunks.size(); ++c) {
    Chunk& ch = chunks[c];
    ch.begin = first + static_cast<int64_t>(c) * chunk_size, ch.end = std::min(end, ch.begin + chunk_size);
    ch.results.resize(static_cast<size_t>(ch.end - ch.begin));
    ch.pending = ch.end - ch.begin;
  }
  auto chunk_of = [&](int64_t i) -> Chunk& { return chunks[static_cast<size_t>((i - first) / chunk_size)]; };
  auto result_of = [&](int64_t i) -> TaskResult& {
    Chunk& ch = chunk_of(i);
    return ch.results[static_cast<size_t>(i - ch.begin)];
  };
  std::mutex chunk_mutex;
  std::condition_variable chunk_changed;
  int running = 0;  // workers not yet returned; guarded by chunk_mutex
  auto task_done = [&](int64_t i) {
    std::lock_guard lock(chunk_mutex);
    if (--chunk_of(i).pending == 0) chunk_changed.notify_all();
  };
  int64_t next = first;  // guarded by decoder.mutex
  auto worker = [&]() {
    PreparedFrame frame, mirrored;
    RenderBuffers buffers;
    cv::Mat image;
    Timers t;
    for (;;) {
      auto t0 = std::chrono::steady_clock::now();
      const DecodedSource claim = decoder.claim_and_decode(tasks, next, end);
      if (claim.index < 0) break;
      // A pair's unmirrored view first: the mirrored one then mirrors its prepared frame.
      int64_t order[2] = {claim.index, claim.index + 1};
      if (claim.count == 2 && tasks[claim.index].flip) std::swap(order[0], order[1]);
      bool frame_is_unmirrored = false;  // `frame` holds order[0]'s preparation, an unmirrored view
      for (int g = 0; g < claim.count; ++g) {
        const int64_t i = order[g];
        const ImageTask& task = tasks[i];
        TaskResult& res = result_of(i);
        if (g > 0) t0 = std::chrono::steady_clock::now();
        try {
          if (task.status != storage::ImageStatus::kOk || task.image.empty())
            throw_input_error(task.image.string(), "frame {} of {} / {}: no usable image (status {})",
                              task.frame_index, task.sequence, task.image_camera, storage::to_string(task.status));
          SampleSource source;
          source.image = task.image.string();
          source.flip = task.flip;
          source.flip_after_prepare = task.flip;
          if (!task.garment_mask.empty()) {
            source.garment_mask = task.garment_mask.string();
            source.skin_ids = o.truth_skin_ids;
          }
          source.context = {{"session", task.session},   {"sequence", task.sequence},
                            {"frame_index", task.frame_index}, {"camera", task.camera},
                            {"image_camera", task.image_camera}};
          const PreparedFrame* prepared = &frame;
          if (task.flip && frame_is_unmirrored) {
            mirror_prepared_frame(frame, task.labels, mirrored);
            prepared = &mirrored;
            t.prepare += seconds_since(t0);
          } else {
            cv::Mat decoded;
            try {
              decoded = claim.read(task.image);  // a still (the fast PNG path), or "<video>#<frame>"
              if (!task.decoded_before)
                res.image_check = storage::ImageCheckRow{task.frame, task.image_camera_id, storage::ImageStatus::kOk,
                                                         decoded.cols, decoded.rows, {}};
            } catch (const InputError& e) {
              // The first stage to find that the file does not decode records it (once, for every stage).
              res.image_check = storage::ImageCheckRow{
                  task.frame, task.image_camera_id,
                  frame_file_exists(task.image) ? storage::ImageStatus::kUnreadable : storage::ImageStatus::kMissing,
                  0, 0, fmt::format("augment: {}", e.what())};
              throw;
            }
            SourceFrame src = source_from_image(std::move(decoded), source, task.image.string());
            src.labels = task.labels;
            t.decode += seconds_since(t0);
            t0 = std::chrono::steady_clock::now();
            prepare_frame(src, o.settings, frame, task.image.string());
            frame_is_unmirrored = !task.flip;
            t.prepare += seconds_since(t0);
          }
          const int m = task.flip ? 1 : 0;
          const fs::path rel_dir = fs::path(task.session) / task.sequence / task.camera;
          fs::create_directories(out_abs / rel_dir);
          for (int k = 0; k < o.per_frame; ++k) {
            t0 = std::chrono::steady_clock::now();
            SampleDocument doc;
            doc.settings = o.settings;
            doc.source = source;
            doc.output_format = o.format;
            const std::string key = fmt::format("{}/{}/{}/{}/{}/{}", task.session, task.sequence, task.frame_index,
                                                task.camera, task.image_camera, k);
            doc.params = draw_sample_params(o.seed, key, o.draw, library, o.settings.output);
            Keypoints labels;
            render_sample(*prepared, doc.params, library.canvas(library.index_of(doc.params.background)),
                          o.settings, buffers, image, labels);
            t.render += seconds_since(t0);
            t0 = std::chrono::steady_clock::now();
            const fs::path rel = rel_dir / fmt::format("{:06d}_{}_{}.{}", task.frame_index,
                                                       task.flip ? "from_" + task.image_camera : "own", k, o.format);
            write_image_fast(out_abs / rel, image);
            t.encode += seconds_since(t0);
            storage::SampleRow row;
            row.source_frame = task.frame;
            row.source_camera = task.camera_id;
            row.job = job.id;
            row.job_seed = o.seed;
            row.sample_index = k + static_cast<int64_t>(o.per_frame) * m;
            row.params = doc.to_json();
            row.image_path = rel.generic_string();
            row.width_px = image.cols;
            row.height_px = image.rows;
            row.labels = to_rows(labels);
            res.rows.push_back(std::move(row));
          }
        } catch (const InputError& e) {
          res.rows.clear();
          res.skipped = true;
          res.message = e.what();
        } catch (...) {
          // A write error (a full disk) or a bug: the job fails here. No new
          // image is started; the ones in flight finish. A pair's task not
          // yet done fails with it.
          res.failure = std::current_exception();
          for (int r = g + 1; r < claim.count; ++r) result_of(order[r]).failure = res.failure;
          decoder.stop(next, end);
          for (int r = g; r < claim.count; ++r) progress.advance(), task_done(order[r]);
          break;
        }
        progress.advance();
        task_done(i);
      }
    }
    std::lock_guard lock(timer_mutex);
    totals.decode += t.decode, totals.prepare += t.prepare, totals.render += t.render, totals.encode += t.encode;
  };
  std::vector<std::thread> pool;
  // Workers stop and are joined whatever leaves this scope (a store error too).
  auto stop_and_join = [&] {
    decoder.stop(next, end);
    for (auto& th : pool)
      if (th.joinable()) th.join();
  };
  struct JoinOnExit {
    std::function<void()> f;
    ~JoinOnExit() { f(); }
  } join_on_exit{stop_and_join};
  running = n_threads;
  for (int w = 0; w < n_threads; ++w)
    pool.emplace_back([&] {
      worker();
      std::lock_guard lock(chunk_mutex);
      --running;
      chunk_changed.notify_all();
    });
  for (Chunk& ch : chunks) {
    bool unfinished = false;
    {
      std::unique_lock lock(chunk_mutex);
      chunk_changed.wait(lock, [&] { return ch.pending == 0 || running == 0; });
      unfinished = ch.pending > 0;
    }
    // Images are handed out in order, so on a failure every image before the
    // first failed one is complete: those commit, and the job resumes at the
    // failed one. The sample files of the failed image and of any later one
    // that finished meanwhile have no rows: they are removed (the rerun
    // writes them again, the same bytes). (Tasks left unclaimed, after a
    // failure only, come after it.)
    int64_t done_end = ch.end;
    for (int64_t i = ch.begin; i < ch.end; ++i)
      if (result_of(i).failure) {
        done_end = i;
        break;
      }
    if (unfinished && done_end == ch.end)  // (every worker returned, none failed: cannot happen)
      throw std::logic_error("augment: the workers stopped before the images were done");
    if (done_end < ch.end) stop_and_join();  // nothing is written after the clean-up below
    const auto t_db = std::chrono::steady_clock::now();
    std::vector<storage::SampleRow> rows;
    std::vector<storage::ImageCheckRow> checks;
    for (int64_t i = ch.begin; i < done_end; ++i) {
      TaskResult& r = result_of(i);
      if (r.image_check) checks.push_back(*r.image_check);
      if (r.skipped) {
        spdlog::warn("augment: skipped: {}", r.message);
        ++summary.images_skipped;
        continue;
      }
      ++summary.images_rendered;
      for (auto& row : r.rows) rows.push_back(std::move(row));
    }
    storage::Transaction tx = store.transaction();
    store.upsert_samples(rows);
    store.record_image_checks(checks);
    store.advance_job_cursor(job.id, done_end);
    tx.commit();
    summary.samples_written += static_cast<int64_t>(rows.size());
    summary.db_s += seconds_since(t_db);
    if (done_end < ch.end) {
      std::string what;
      try {
        std::rethrow_exception(result_of(done_end).failure);
      } catch (const std::exception& e) {
        what = e.what();
      } catch (...) {
        what = "unknown error";
      }
      int64_t removed = 0;
      for (int64_t i = done_end; i < end; ++i)
        for (const auto& row : result_of(i).rows) {
          std::error_code ec;
          removed += fs::remove(out_abs / row.image_path, ec) ? 1 : 0;
        }
      const std::string message = fmt::format(
          "augment: {}; {} of {} images done{}; the job stays resumable: run the same command again to continue "
          "from image {}",
          what, done_end, summary.images_total,
          removed ? fmt::format(" ({} sample files of unfinished images removed)", removed) : "", done_end + 1);
      try {
        store.finish_job(job.id, storage::JobStatus::kFailed, message);
      } catch (const Error&) {
        // The store's own disk is full too: the job stays 'running' (it
        // resumes the same way) and the message above is the one to report.
      }
      progress.finish();
      throw JobError(message);
    }
    std::vector<TaskResult>().swap(ch.results);
  }
  stop_and_join();
  progress.finish();
  if (end == summary.images_total) {
    store.finish_job(job.id, storage::JobStatus::kDone);
    summary.finished = true;
  }
  summary.decode_s = totals.decode, summary.prepare_s = totals.prepare;
  summary.render_s = totals.render, summary.encode_s = totals.encode;
  summary.wall_s = seconds_since(t_start);
  return summary;
}

}  // namespace egocap::augment
