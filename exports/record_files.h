#pragma once
// Helpers the file-based exporters share: a record's flat file stem, its
// image's size, and the image file placed in an export folder (linked, or
// flipped for a mirrored record). A record's image is a stored frame path
// (core/frame_source.h): a still, or "<video>#<frame>", which no reader of an
// export could open; a video frame is therefore exported decoded, as a PNG.

#include <filesystem>
#include <string>
#include <utility>

#include "core/frame_source.h"
#include "core/image_writer_pool.h"
#include "storage/export_records.h"
#include "storage/recent_frames.h"

namespace egocap::exports {

/// "<session>__<sequence>__<camera>[_from_<image camera>]__<frame, 6 digits>":
/// unique per record, no dots (WebDataset takes the key up to the first dot)
/// and no folders. Characters other than [A-Za-z0-9_-] become '-'.
std::string record_stem(const storage::ExportRecord& record);

/// The image's size in pixels (width, height): the decoded size the store
/// recorded, else the camera model's, else the file's header (decoded).
std::pair<int, int> record_image_size(const storage::ExportRecord& record);

/// Whether the record's image is a frame of a video ("<video>#<frame>").
/// InputError naming the path when its frame number is malformed.
bool is_video_frame(const storage::ExportRecord& record);

/// Places the record's image at `dest`: a symbolic link to the absolute
/// source path for an original record (nothing copied), a horizontally
/// flipped copy (decoded, flipped, encoded in the source's format) for a
/// mirrored one; a video frame decoded (and flipped when mirrored) and
/// encoded by dest's extension (image_extension: PNG). Atomic (temporary + rename); a destination that exists
/// already is kept (a resumed export does not redo it). Returns true when it
/// wrote something. JobError naming `dest` on a failed write, InputError
/// naming the source when a mirrored source or a video frame does not decode.
/// Frames are read through `frames` (one open reader per video: records in
/// frame order decode each video frame once, not by a seek). With `writer`,
/// an image to encode is handed to it (written on its threads; its failure
/// surfaces at its next put() or finish(), which the caller calls before
/// publishing anything that names the image).
bool place_image(const storage::ExportRecord& record, const std::filesystem::path& dest, storage::RecentFrameReader& frames,
                 ImageWriterPool* writer = nullptr);

/// The file extension of the record's image (".png" when it has none, and for
/// a video frame).
std::string image_extension(const storage::ExportRecord& record);

/// Creates the folder `dir` and its parents (nothing when it exists);
/// JobError "<dir>: cannot create the folder: <why>" when that fails.
void create_folder(const std::filesystem::path& dir);

}  // namespace egocap::exports
