#include "exports/hdf5_export.h"

#include <hdf5.h>

#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/log.h"
#include "core/skeleton.h"
#include "exports/record_files.h"
#include "storage/atomic_file.h"
#include "storage/export_records.h"

namespace egocap::exports {

void Hdf5ExportOptions::validate(const std::string& where) const {
  if (out_dir.empty()) throw_input_error(where, "out_dir: empty");
  if (chunk_records < 1) throw_input_error(where, "chunk_records: expected >= 1, got {}", chunk_records);
  if (deflate_level < 0 || deflate_level > 9) throw_input_error(where, "deflate_level: expected 0..9, got {}", deflate_level);
}

std::string Hdf5ExportSummary::brief() const {
  return fmt::format("export hdf5: {} files, {} records ({} with 3D joints), {} images skipped (not ok)", files.size(),
                     records, with_joints, skipped_images);
}

namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

/// An HDF5 handle closed by the given function (who owns what: this object).
class Handle {
 public:
  Handle() = default;
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  Handle(Handle&& o) noexcept : id_(o.id_), close_(o.close_) { o.id_ = -1; }
  Handle& operator=(Handle&& o) noexcept {
    reset();
    id_ = o.id_, close_ = o.close_, o.id_ = -1;
    return *this;
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  ~Handle() { reset(); }
  hid_t get() const { return id_; }
  /// Closes now; returns the close function's status (negative: failed).
  herr_t reset() {
    herr_t s = 0;
    if (id_ >= 0 && close_) s = close_(id_);
    id_ = -1;
    return s;
  }

 private:
  hid_t id_ = -1;
  herr_t (*close_)(hid_t) = nullptr;
};

/// One file being written: appendable datasets, buffered per chunk.
class SequenceFile {
 public:
  SequenceFile(const std::filesystem::path& path, const Hdf5ExportOptions& options) : path_(path), options_(options) {
    // The file is built in memory (HDF5's core driver, no backing store) and
    // written by storage::AtomicFile at close(): a full disk is then an error
    // of ours to report, never an HDF5 file left half-closed (libhdf5 keeps a
    // file whose close failed open, and crashes at exit on it).
    Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    H5Pset_fapl_core(fapl.get(), 16 << 20, 0);
    Handle fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose);
    H5Pset_obj_track_times(fcpl.get(), 0);  // no timestamps: the same store gives the same bytes
    file_ = Handle(H5Fcreate(path.filename().c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()), H5Fclose);
    if (file_.get() < 0) fail("cannot create the file");
    str_type_ = Handle(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(str_type_.get(), H5T_VARIABLE);
    H5Tset_cset(str_type_.get(), H5T_CSET_UTF8);
    add("image_path", str_type_.get(), {});
    add("mirrored", H5T_NATIVE_UINT8, {});
    add("frame_index", H5T_NATIVE_INT64, {});
    add("timestamp_s", H5T_NATIVE_DOUBLE, {});
    add("camera_index", H5T_NATIVE_INT32, {});
    add("image_size", H5T_NATIVE_INT32, {2});
    add("keypoints_2d", H5T_NATIVE_DOUBLE, {kNumLabels, 2});
    add("visibility", H5T_NATIVE_UINT8, {kNumLabels});
    add("has_joints", H5T_NATIVE_UINT8, {});
    add("joints_3d_camera", H5T_NATIVE_DOUBLE, {kNumLabels, 3});
    add("joints_3d_head", H5T_NATIVE_DOUBLE, {kNumLabels, 3});
    add("world_from_rig", H5T_NATIVE_DOUBLE, {4, 4});
  }
  ~SequenceFile() {
    datasets_.clear();
    file_.reset();
  }

  void append(const storage::ExportRecord& rec, int camera_index) {
    paths_.push_back(rec.image.first.image_path);
    u8_["mirrored"].push_back(rec.mirrored ? 1 : 0);
    i64_["frame_index"].push_back(rec.image.first.frame_index);
    f64_["timestamp_s"].push_back(rec.image.first.timestamp_s);
    i32_["camera_index"].push_back(camera_index);
    const auto [w, h] = record_image_size(rec);
    i32_["image_size"].insert(i32_["image_size"].end(), {w, h});
    auto& kp = f64_["keypoints_2d"];
    auto& vis = u8_["visibility"];
    for (int l = 0; l < kNumLabels; ++l) {
      kp.push_back(rec.visibility[l] ? rec.uv_px[l].x() : kNan);
      kp.push_back(rec.visibility[l] ? rec.uv_px[l].y() : kNan);
      vis.push_back(static_cast<uint8_t>(rec.visibility[l]));
    }
    u8_["has_joints"].push_back(rec.has_joints ? 1 : 0);
    auto& jc = f64_["joints_3d_camera"];
    auto& jh = f64_["joints_3d_head"];
    for (int l = 0; l < kNumLabels; ++l)
      for (int i = 0; i < 3; ++i) {
        jc.push_back(rec.has_joints ? rec.joints_in_camera_m[l][i] : kNan);
        jh.push_back(rec.has_joints ? rec.joints_in_head_m[l][i] : kNan);
      }
    auto& pose = f64_["world_from_rig"];
    const Mat4 m = rec.world_from_rig ? rec.world_from_rig->matrix() : Mat4::Constant(kNan);
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) pose.push_back(m(r, c));
    if (++pending_ >= static_cast<size_t>(options_.chunk_records)) flush();
  }

  void set_attribute(const std::string& name, const std::string& value) {
    Handle space(H5Screate(H5S_SCALAR), H5Sclose);
    Handle attr(H5Acreate2(file_.get(), name.c_str(), str_type_.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    const char* p = value.c_str();
    if (attr.get() < 0 || H5Awrite(attr.get(), str_type_.get(), &p) < 0) fail("cannot write attribute " + name);
  }

  void close() {
    flush();
    datasets_.clear();
    if (H5Fflush(file_.get(), H5F_SCOPE_GLOBAL) < 0) fail("cannot finish the file");
    const ssize_t size = H5Fget_file_image(file_.get(), nullptr, 0);
    if (size < 0) fail("cannot finish the file");
    std::string image(static_cast<size_t>(size), '\0');
    if (H5Fget_file_image(file_.get(), image.data(), image.size()) != size) fail("cannot finish the file");
    file_.reset();
    storage::AtomicFile out(path_);
    out.put(image);
    out.close();
  }

  int64_t records() const { return written_ + static_cast<int64_t>(pending_); }

 private:
  struct Dataset {
    Handle id;
    hid_t type;
    std::vector<hsize_t> tail;  ///< dims after N
  };

  [[noreturn]] void fail(const std::string& what) { throw JobError(fmt::format("{}: HDF5: {}", path_.string(), what)); }

  void add(const std::string& name, hid_t type, std::vector<hsize_t> tail) {
    std::vector<hsize_t> dims{0}, max{H5S_UNLIMITED}, chunk{static_cast<hsize_t>(options_.chunk_records)};
    for (hsize_t t : tail) dims.push_back(t), max.push_back(t), chunk.push_back(t);
    Handle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), max.data()), H5Sclose);
    Handle plist(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
    H5Pset_obj_track_times(plist.get(), 0);
    H5Pset_chunk(plist.get(), static_cast<int>(chunk.size()), chunk.data());
    if (options_.deflate_level > 0 && H5Zfilter_avail(H5Z_FILTER_DEFLATE) > 0) H5Pset_deflate(plist.get(), options_.deflate_level);
    Handle ds(H5Dcreate2(file_.get(), name.c_str(), type, space.get(), H5P_DEFAULT, plist.get(), H5P_DEFAULT), H5Dclose);
    if (ds.get() < 0) fail("cannot create dataset " + name);
    datasets_[name] = Dataset{std::move(ds), type, std::move(tail)};
  }

  void write(const std::string& name, const void* data) {
    Dataset& d = datasets_.at(name);
    std::vector<hsize_t> size{static_cast<hsize_t>(written_ + static_cast<int64_t>(pending_))}, start{static_cast<hsize_t>(written_)},
        count{pending_};
    for (hsize_t t : d.tail) size.push_back(t), start.push_back(0), count.push_back(t);
    if (H5Dset_extent(d.id.get(), size.data()) < 0) fail("cannot extend dataset " + name);
    Handle file_space(H5Dget_space(d.id.get()), H5Sclose);
    H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr);
    Handle mem_space(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr), H5Sclose);
    if (H5Dwrite(d.id.get(), d.type, mem_space.get(), file_space.get(), H5P_DEFAULT, data) < 0)
      fail("writing dataset " + name + " failed");
  }

  void flush() {
    if (pending_ == 0) return;
    std::vector<const char*> ptrs;
    for (const auto& p : paths_) ptrs.push_back(p.c_str());
    write("image_path", ptrs.data());
    for (auto& [name, v] : u8_) write(name, v.data()), v.clear();
    for (auto& [name, v] : i32_) write(name, v.data()), v.clear();
    for (auto& [name, v] : i64_) write(name, v.data()), v.clear();
    for (auto& [name, v] : f64_) write(name, v.data()), v.clear();
    paths_.clear();
    written_ += static_cast<int64_t>(pending_);
    pending_ = 0;
  }

  std::filesystem::path path_;
  const Hdf5ExportOptions& options_;
  Handle file_, str_type_;
  std::map<std::string, Dataset> datasets_;
  std::vector<std::string> paths_;
  std::map<std::string, std::vector<uint8_t>> u8_;
  std::map<std::string, std::vector<int32_t>> i32_;
  std::map<std::string, std::vector<int64_t>> i64_;
  std::map<std::string, std::vector<double>> f64_;
  size_t pending_ = 0;
  int64_t written_ = 0;
};

std::string clean_name(const std::string& s) {
  std::string out = s;
  for (char& c : out)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-')) c = '-';
  return out;
}

}  // namespace

Hdf5ExportSummary export_hdf5(const storage::Store& store, const Hdf5ExportOptions& options) {
  options.validate("export hdf5");
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // errors become JobErrors naming the file, not a stack on stderr
  Hdf5ExportSummary summary;
  create_folder(options.out_dir);
  storage::Label2dQuery q;
  q.session = options.session;
  q.sequence = options.sequence;
  q.include_mirrored = options.include_mirrored;
  storage::ExportRecordReader reader(store, q);
  storage::ExportRecord rec;
  std::unique_ptr<SequenceFile> file;
  std::string key;
  std::map<int, int> local_camera;  // reader's camera index -> this file's
  nlohmann::json cameras = nlohmann::json::array();
  const auto finish = [&] {
    if (!file) return;
    file->set_attribute("cameras_json", cameras.dump());
    file->close();
    file.reset();
  };
  while (reader.next(rec)) {
    const auto& r = rec.image.first;
    const std::string this_key = r.session + "\n" + r.sequence;
    if (!file || this_key != key) {
      finish();
      key = this_key;
      local_camera.clear();
      cameras = nlohmann::json::array();
      const auto path = options.out_dir / (clean_name(r.session) + "__" + clean_name(r.sequence) + ".h5");
      file = std::make_unique<SequenceFile>(path, options);
      nlohmann::json names = nlohmann::json::array(), flip = nlohmann::json::array();
      for (int l = 0; l < kNumLabels; ++l) names.push_back(std::string(kLabelNames[l])), flip.push_back(kLabelFlip[l]);
      file->set_attribute("format", "egocap-hdf5-1");
      file->set_attribute("session", r.session);
      file->set_attribute("sequence", r.sequence);
      file->set_attribute("subject", r.subject);
      file->set_attribute("split", storage::to_string(r.split));
      file->set_attribute("session_root", rec.session_root);
      file->set_attribute("label_names", names.dump());
      file->set_attribute("flip_idx", flip.dump());
      summary.files.push_back(path);
    }
    auto it = local_camera.find(rec.camera->index);
    if (it == local_camera.end()) {
      it = local_camera.emplace(rec.camera->index, static_cast<int>(cameras.size())).first;
      nlohmann::json c = rec.camera->to_json();
      c["id"] = it->second + 1;
      cameras.push_back(c);
    }
    file->append(rec, it->second);
    ++summary.records;
    summary.with_joints += rec.has_joints;
  }
  finish();
  summary.skipped_images = reader.skipped();
  return summary;
}

}  // namespace egocap::exports
