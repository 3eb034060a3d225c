// Round trips of every table, constraints, transactions, jobs.

#include <type_traits>
#include <unordered_set>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>

#include "core/error.h"
#include "storage/store.h"
#include "tests/storage/fixture.h"

namespace egocap::storage {
namespace {

using ::testing::HasSubstr;
using testing::fresh_dir;
using testing::labels_for;
using testing::make_small_session;

// Strong ids: no silent conversions between kinds or from integers.
static_assert(!std::is_convertible_v<int64_t, FrameId>);
static_assert(!std::is_convertible_v<FrameId, CameraId>);
static_assert(!std::is_convertible_v<FrameId, int64_t>);
static_assert(std::is_constructible_v<FrameId, int64_t>);

// SQLite REAL is an IEEE double, so values come back bit-exact; quaternions
// pass through Rigid3's normalising constructor on read, which may move the
// last bit of an already-unit quaternion: 1e-15.
constexpr double kQuatTol = 1e-15;

void expect_rigid_eq(const Rigid3& a, const Rigid3& b) {
  EXPECT_NEAR(a.rotation.w(), b.rotation.w(), kQuatTol);
  EXPECT_NEAR(a.rotation.x(), b.rotation.x(), kQuatTol);
  EXPECT_NEAR(a.rotation.y(), b.rotation.y(), kQuatTol);
  EXPECT_NEAR(a.rotation.z(), b.rotation.z(), kQuatTol);
  EXPECT_EQ(a.translation, b.translation);
}

TEST(StrongIds, AreHashableAndOrdered) {
  std::unordered_set<FrameId> set{FrameId{1}, FrameId{2}, FrameId{1}};
  EXPECT_EQ(set.size(), 2u);
  EXPECT_LT(FrameId{1}, FrameId{2});
  EXPECT_EQ(CameraId{3}, CameraId{3});
}

TEST(StoreTables, EntitiesRoundTripAndUpsertKeepsIds) {
  Store store = Store::open(fresh_dir() / "db.sqlite");
  const auto s = make_small_session(store, 4);

  const SessionRow session = store.get_session(s.session);
  EXPECT_EQ(session.name, "synth-seed1");
  EXPECT_EQ(session.root_path, "/data/synth-seed1");
  EXPECT_EQ(session.manifest, (nlohmann::json{{"format", "egocap-session"}, {"version", 1}}));
  // Upsert by name: same id, new values.
  EXPECT_EQ(store.upsert_session({"synth-seed1", "/moved", {{"version", 1}}}), s.session);
  EXPECT_EQ(store.get_session(s.session).root_path, "/moved");
  ASSERT_EQ(store.sessions().size(), 1u);

  const auto subjects = store.subjects(s.session);
  ASSERT_EQ(subjects.size(), 2u);
  EXPECT_EQ(subjects[0].id, s.train_subject);
  EXPECT_EQ(subjects[1].row.name, "s02");
  EXPECT_EQ(subjects[1].row.split, Split::kValidation);
  EXPECT_EQ(store.upsert_subject({s.session, "s02", Split::kTrain}), s.validation_subject);
  EXPECT_EQ(store.subjects(s.session)[1].row.split, Split::kTrain);
  EXPECT_EQ(store.find_subject(s.session, "s01"), s.train_subject);
  EXPECT_FALSE(store.find_subject(s.session, "s99"));

  const CameraRow cam = store.get_camera(s.static_cam);
  EXPECT_EQ(cam.kind, CameraKind::kStatic);
  EXPECT_EQ(cam.model["fx"], 800.0);
  ASSERT_TRUE(cam.cam_from_world);
  EXPECT_FALSE(cam.rig_from_camera);
  expect_rigid_eq(*cam.cam_from_world, Rigid3::from_rotation_vector(Vec3(0.1, -0.2, 0.3), Vec3(1.0, 2.0, 3.0)));
  const CameraRow fish = store.get_camera(s.fisheye_right);
  EXPECT_EQ(fish.kind, CameraKind::kFisheye);
  ASSERT_TRUE(fish.rig_from_camera);
  EXPECT_EQ(fish.rig_from_camera->translation, Vec3(0.08, 0, 0));
  const auto cams = store.cameras(s.session);
  ASSERT_EQ(cams.size(), 3u);
  EXPECT_EQ(cams[0].row.name, "cam00");
  EXPECT_EQ(store.find_camera(s.session, "fisheye_left"), s.fisheye_left);
  // A fisheye camera cannot carry cam_from_world.
  CameraRow bad = fish;
  bad.cam_from_world = Rigid3::identity();
  EXPECT_THROW(store.upsert_camera(bad), InputError);

  const SequenceRow walk = store.get_sequence(s.walk);
  EXPECT_EQ(walk.name, "walk");
  EXPECT_EQ(walk.subject, s.train_subject);
  EXPECT_EQ(walk.frame_rate_hz, 30.0);
  EXPECT_EQ(walk.num_frames, 4);
  EXPECT_EQ(store.sequences(s.session).size(), 2u);
  EXPECT_EQ(store.find_sequence(s.session, "jump"), s.jump);
  SequenceRow calib{s.session, std::nullopt, "calib", SequenceKind::kFisheyeCalibration, 10.0, 0};
  const SequenceId calib_id = store.upsert_sequence(calib);
  EXPECT_FALSE(store.get_sequence(calib_id).subject);
  EXPECT_EQ(store.get_sequence(calib_id).kind, SequenceKind::kFisheyeCalibration);
  // CHECK constraint: a frame rate must be positive.
  calib.frame_rate_hz = 0;
  try {
    store.upsert_sequence(calib);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("CHECK constraint failed"));
    EXPECT_THAT(e.what(), HasSubstr("sequence 'calib'"));
  }

  const auto frames = store.frames(s.jump);
  ASSERT_EQ(frames.size(), 4u);
  EXPECT_EQ(frames[3].row.index, 3);
  EXPECT_EQ(frames[3].row.timestamp_s, 3 / 25.0);
  EXPECT_EQ(frames[3].id, s.jump_frames[3]);
  EXPECT_EQ(store.find_frame(s.jump, 2), s.jump_frames[2]);
  // Re-writing a frame keeps its id.
  EXPECT_EQ(store.upsert_frames(std::vector<FrameRow>{{s.jump, 2, 0.5}}).at(0), s.jump_frames[2]);
  EXPECT_EQ(store.frames(s.jump)[2].row.timestamp_s, 0.5);

  const auto images = store.frame_images(s.walk_frames[1]);
  ASSERT_EQ(images.size(), 3u);
  EXPECT_EQ(images[1].camera, s.fisheye_left);
  EXPECT_EQ(images[1].image_path, "sequences/walk/fisheye_left/1.png");
  store.upsert_frame_images(std::vector<FrameImageRow>{{s.walk_frames[1], s.fisheye_left, "", ImageStatus::kMissing}});
  EXPECT_EQ(store.frame_images(s.walk_frames[1])[1].status, ImageStatus::kMissing);
  // An 'ok' image needs a path (CHECK).
  EXPECT_THROW(store.upsert_frame_images(std::vector<FrameImageRow>{{s.walk_frames[1], s.fisheye_left, "",
                                                                      ImageStatus::kOk}}),
               InputError);
}

TEST(StoreTables, RigPosesRoundTrip) {
  Store store = Store::open(fresh_dir() / "db.sqlite");
  const auto s = make_small_session(store, 3);
  Eigen::Matrix<double, 6, 6> cov;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) cov(r, c) = r * 10 + c + 0.5;  // not symmetric: catches a transposed layout
  RigPoseRow ok;
  ok.frame = s.walk_frames[0];
  ok.world_from_rig = Rigid3::from_rotation_vector(Vec3(0.3, 0.2, -1.1), Vec3(0.5, -0.25, 1.7));
  ok.status = RigPoseStatus::kOk;
  ok.num_views = 4;
  ok.num_corners = 96;
  ok.rms_px = 0.31;
  ok.sigma_rotation_rad = 1e-3;
  ok.sigma_translation_m = 2e-4;
  ok.covariance = cov;
  RigPoseRow single = ok;
  single.frame = s.walk_frames[1];
  single.status = RigPoseStatus::kSingleView;
  single.num_views = 1;
  single.covariance.reset();
  single.sigma_rotation_rad = NAN;
  RigPoseRow missing;
  missing.frame = s.walk_frames[2];
  missing.status = RigPoseStatus::kMissing;
  store.upsert_rig_poses(std::vector<RigPoseRow>{ok, single, missing});

  const auto poses = store.rig_poses(s.walk);
  ASSERT_EQ(poses.size(), 3u);
  expect_rigid_eq(*poses[0].world_from_rig, *ok.world_from_rig);
  EXPECT_EQ(poses[0].num_corners, 96);
  EXPECT_EQ(poses[0].rms_px, 0.31);
  EXPECT_EQ(poses[0].sigma_translation_m, 2e-4);
  ASSERT_TRUE(poses[0].covariance);
  EXPECT_EQ(*poses[0].covariance, cov);
  EXPECT_EQ(poses[1].status, RigPoseStatus::kSingleView);
  EXPECT_TRUE(std::isnan(poses[1].sigma_rotation_rad));
  EXPECT_FALSE(poses[1].covariance);
  EXPECT_EQ(poses[2].status, RigPoseStatus::kMissing);
  EXPECT_FALSE(poses[2].world_from_rig);
  EXPECT_TRUE(std::isnan(poses[2].rms_px));
  EXPECT_FALSE(store.rig_pose(s.jump_frames[0]));
  // Upsert replaces.
  single.status = RigPoseStatus::kInterpolated;
  store.upsert_rig_poses(std::vector<RigPoseRow>{single});
  EXPECT_EQ(store.rig_pose(s.walk_frames[1])->status, RigPoseStatus::kInterpolated);
  // A pose for a 'missing' status, or none for 'ok', is refused.
  missing.world_from_rig = Rigid3::identity();
  EXPECT_THROW(store.upsert_rig_poses(std::vector<RigPoseRow>{missing}), InputError);
  RigPoseRow no_pose = ok;
  no_pose.world_from_rig.reset();
  EXPECT_THROW(store.upsert_rig_poses(std::vector<RigPoseRow>{no_pose}), InputError);
}

TEST(StoreTables, MocapJointsLabelsSamplesQcRoundTrip) {
  Store store = Store::open(fresh_dir() / "db.sqlite");
  const auto s = make_small_session(store, 3);
  const FrameId f = s.walk_frames[1];

  std::vector<MocapJointRow> joints;
  for (int l = 0; l < kNumLabels; ++l)
    joints.push_back({f, static_cast<Label>(l), Vec3(0.1 * l, -0.2 * l, 1.5 + 0.01 * l), "bvh:walk.bvh"});
  joints.push_back({f, Label::kHead, Vec3(0, 0, 1.8), "truth"});
  store.upsert_mocap_joints(joints);
  const auto back = store.mocap_joints(f);
  ASSERT_EQ(back.size(), 19u);
  EXPECT_EQ(back[0].source, "bvh:walk.bvh");
  EXPECT_EQ(back[5].label, Label::kRightHand);
  EXPECT_EQ(back[5].position_in_world_m, Vec3(0.5, -1.0, 1.55));
  EXPECT_EQ(back[18].source, "truth");

  // Originals in both cameras, plus the right camera mirrored onto the left.
  auto left = labels_for(f, s.fisheye_left, std::nullopt, 1);
  left[3].visibility = Visibility::kNotLabelled;
  left[3].uv_px = Vec2(NAN, NAN);
  left[4].flags = label_flags::kWeakRigPose | label_flags::kInterpolatedRigPose;
  store.upsert_labels_2d(left);
  store.upsert_labels_2d(labels_for(f, s.fisheye_right, std::nullopt, 2));
  store.upsert_labels_2d(labels_for(f, s.fisheye_left, s.fisheye_right, 3));
  const auto l2d = store.labels_2d(f, s.fisheye_left);
  ASSERT_EQ(l2d.size(), 36u);
  EXPECT_FALSE(l2d[0].mirrored_from);
  EXPECT_EQ(l2d[0].uv_px, Vec2(10.25, 100.5));
  EXPECT_EQ(l2d[3].visibility, Visibility::kNotLabelled);
  EXPECT_TRUE(std::isnan(l2d[3].uv_px.x()));
  EXPECT_EQ(l2d[4].flags, label_flags::kWeakRigPose | label_flags::kInterpolatedRigPose);
  EXPECT_EQ(l2d[17].visibility, Visibility::kOccluded);
  EXPECT_EQ(l2d[18].mirrored_from, s.fisheye_right);
  EXPECT_EQ(l2d[18].flags, label_flags::kMirrored);
  EXPECT_EQ(l2d[20].uv_px, Vec2(32.25, 102.5));
  // Upsert replaces the label in place.
  auto again = labels_for(f, s.fisheye_left, std::nullopt, 5);
  store.upsert_labels_2d(std::span(again).subspan(0, 1));
  EXPECT_EQ(store.labels_2d(f, s.fisheye_left)[0].uv_px, Vec2(50.25, 100.5));
  EXPECT_EQ(store.labels_2d(f, s.fisheye_left).size(), 36u);
  // Validation names the row.
  auto wrong = labels_for(f, s.fisheye_left, std::nullopt, 1);
  wrong[7].flags = label_flags::kMirrored;  // mirrored flag without mirrored_from
  try {
    store.upsert_labels_2d(wrong);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("row 7"));
    EXPECT_THAT(e.what(), HasSubstr("kMirrored"));
  }
  // Labels only for fisheye cameras (composite foreign key on (id, kind)),
  // also as the image camera of a mirrored label.
  try {
    store.upsert_labels_2d(labels_for(f, s.static_cam, std::nullopt, 1));
    FAIL();
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("FOREIGN KEY constraint failed"));
    EXPECT_THAT(e.what(), HasSubstr(fmt::format("camera {} is a static camera", s.static_cam.value)));
  }
  EXPECT_THROW(store.upsert_labels_2d(labels_for(f, s.fisheye_left, s.static_cam, 1)), InputError);
  // A camera that has labels cannot silently become static.
  CameraRow now_static = store.get_camera(s.fisheye_left);
  now_static.kind = CameraKind::kStatic;
  now_static.rig_from_camera.reset();
  EXPECT_THROW(store.upsert_camera(now_static), InputError);
  EXPECT_EQ(store.get_camera(s.fisheye_left).kind, CameraKind::kFisheye);

  // Samples with their labels; upsert by (frame, camera, seed, index).
  const JobResume job = store.begin_or_resume_job("augment-v1", {{"seed", 42}});
  SampleRow sample;
  sample.source_frame = f;
  sample.source_camera = s.fisheye_left;
  sample.job = job.id;
  sample.job_seed = 0xfedcba9876543210ull;  // > INT64_MAX: bit-cast round trip
  sample.sample_index = 3;
  sample.params = {{"gamma", 1.7}, {"mirror", true}, {"scale", 0.92}};
  sample.image_path = "samples/000003.jpg";
  sample.width_px = 640;
  sample.height_px = 512;
  sample.labels = {{Label::kHead, Vec2(320.5, 100.25), Visibility::kVisible},
                   {Label::kLeftFoot, Vec2(NAN, NAN), Visibility::kNotLabelled}};
  const SampleId sid = store.upsert_samples(std::vector<SampleRow>{sample}).at(0);
  const SampleRow sback = store.get_sample(sid);
  EXPECT_EQ(sback.job_seed, 0xfedcba9876543210ull);
  EXPECT_EQ(sback.job, job.id);
  EXPECT_EQ(sback.params, sample.params);
  EXPECT_EQ(sback.image_path, "samples/000003.jpg");
  EXPECT_EQ(sback.width_px, 640);
  ASSERT_EQ(sback.labels.size(), 2u);
  EXPECT_EQ(sback.labels[0].uv_px, Vec2(320.5, 100.25));
  EXPECT_TRUE(std::isnan(sback.labels[1].uv_px.y()));
  sample.labels.pop_back();
  sample.image_path = "samples/000003b.jpg";
  EXPECT_EQ(store.upsert_samples(std::vector<SampleRow>{sample}).at(0), sid);
  EXPECT_EQ(store.get_sample(sid).labels.size(), 1u);
  EXPECT_EQ(store.samples(job.id).size(), 1u);
  EXPECT_EQ(store.samples(f, s.fisheye_left).at(0).row.image_path, "samples/000003b.jpg");

  // QC: camera-less and per-camera results; re-running a check replaces it.
  store.upsert_qc_results(std::vector<QcResultRow>{
      {f, std::nullopt, "tracker_mpjpe_m", 0.12, false, ""},
      {f, s.fisheye_left, "label_coverage", 0.8, true, "3 labels outside the image"},
      {s.walk_frames[0], std::nullopt, "tracker_mpjpe_m", 0.05, false, ""}});
  store.upsert_qc_results(std::vector<QcResultRow>{{f, std::nullopt, "tracker_mpjpe_m", 0.31, true, "suspect"}});
  const auto qc = store.qc_results(s.walk);
  ASSERT_EQ(qc.size(), 3u);
  EXPECT_EQ(qc[0].frame, s.walk_frames[0]);
  EXPECT_EQ(qc[1].check_name, "label_coverage");
  EXPECT_EQ(qc[1].camera, s.fisheye_left);
  EXPECT_EQ(qc[2].value, 0.31);
  EXPECT_TRUE(qc[2].flagged);
  EXPECT_EQ(qc[2].message, "suspect");
  EXPECT_EQ(store.qc_results(s.walk, true).size(), 2u);

  const auto info = store.info();
  auto count = [&](const std::string& t) {
    for (const auto& [name, n] : info.row_counts)
      if (name == t) return n;
    return int64_t{-1};
  };
  EXPECT_EQ(count("labels_2d"), 54);
  EXPECT_EQ(count("mocap_joints"), 19);
  EXPECT_EQ(count("sample_labels"), 1);
  EXPECT_EQ(count("frames"), 6);
  EXPECT_THAT(format_info(info), HasSubstr("labels_2d"));
}

TEST(StoreConstraints, LabelForAMissingFrameFailsNamingIt) {
  Store store = Store::open(fresh_dir() / "db.sqlite");
  const auto s = make_small_session(store, 2);
  // A batch long enough to use the multi-row statement, with one bad row in it.
  std::vector<Label2dRow> rows;
  for (int k = 0; k < 10; ++k) {
    auto one = labels_for(s.walk_frames[k % 2], k < 5 ? s.fisheye_left : s.fisheye_right, std::nullopt, k);
    rows.insert(rows.end(), one.begin(), one.end());
  }
  rows[90].frame = FrameId{999};
  // Avoid duplicate keys making the check ambiguous: all rows are distinct
  // (frame, camera, label) except for repeats that REPLACE, which is fine.
  try {
    store.upsert_labels_2d(rows);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("FOREIGN KEY constraint failed"));
    EXPECT_THAT(e.what(), HasSubstr("frame 999 does not exist"));
    EXPECT_THAT(e.what(), HasSubstr("row 90"));
  }
  // Nothing of the batch was written (one transaction).
  EXPECT_TRUE(store.labels_2d(s.walk_frames[0], s.fisheye_left).empty());
  // Other tables name their missing parent too.
  try {
    store.upsert_frames(std::vector<FrameRow>{{SequenceId{77}, 0, 0.0}});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("sequence 77 does not exist"));
  }
  try {
    store.upsert_rig_poses(std::vector<RigPoseRow>{{FrameId{555}, Rigid3::identity(), RigPoseStatus::kOk, 2, 20,
                                                    0.1, NAN, NAN, std::nullopt}});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("frame 555 does not exist"));
  }
}

TEST(StoreTransactions, RollbackLeavesNothingHalfWritten) {
  Store store = Store::open(fresh_dir() / "db.sqlite");
  const auto s = make_small_session(store, 2);
  const FrameId f = s.walk_frames[0];
  try {
    Transaction tx = store.transaction();
    store.upsert_frames(std::vector<FrameRow>{{s.walk, 10, 1.0}, {s.walk, 11, 1.1}});
    store.upsert_labels_2d(labels_for(f, s.fisheye_left, std::nullopt, 1));
    store.upsert_labels_2d(labels_for(FrameId{12345}, s.fisheye_left, std::nullopt, 1));  // throws
    tx.commit();
    FAIL() << "expected InputError";
  } catch (const InputError&) {
  }
  EXPECT_FALSE(store.in_transaction());
  EXPECT_FALSE(store.find_frame(s.walk, 10));
  EXPECT_TRUE(store.labels_2d(f, s.fisheye_left).empty());

  // Nested: an inner rollback undoes only the inner part.
  {
    Transaction outer = store.transaction();
    store.upsert_labels_2d(labels_for(f, s.fisheye_left, std::nullopt, 1));
    {
      Transaction inner = store.transaction();
      store.upsert_labels_2d(labels_for(f, s.fisheye_right, std::nullopt, 2));
      // inner dies uncommitted
    }
    EXPECT_TRUE(store.in_transaction());
    {
      Transaction inner = store.transaction();
      store.upsert_frames(std::vector<FrameRow>{{s.walk, 20, 2.0}});
      inner.commit();
    }
    outer.commit();
  }
  EXPECT_EQ(store.labels_2d(f, s.fisheye_left).size(), 18u);
  EXPECT_TRUE(store.labels_2d(f, s.fisheye_right).empty());
  EXPECT_TRUE(store.find_frame(s.walk, 20));

  // An uncommitted outer transaction rolls back its committed inner ones.
  {
    Transaction outer = store.transaction();
    {
      Transaction inner = store.transaction();
      store.upsert_frames(std::vector<FrameRow>{{s.walk, 30, 3.0}});
      inner.commit();
    }
  }
  EXPECT_FALSE(store.find_frame(s.walk, 30));
  // Committing out of order is a programming error.
  Transaction outer = store.transaction();
  Transaction inner = store.transaction();
  EXPECT_THROW(outer.commit(), std::logic_error);
}

TEST(StoreTransactions, AWriterWaitsThenReportsTheLock) {
  const auto path = fresh_dir() / "db.sqlite";
  Store a = Store::open(path);
  OpenOptions impatient;
  impatient.busy_timeout_ms = 50;
  Store b = Store::open(path, impatient);
  Transaction tx = a.transaction();
  a.upsert_session({"a", "/a", {}});
  try {
    b.upsert_session({"b", "/b", {}});
    FAIL() << "expected JobError";
  } catch (const JobError& e) {
    EXPECT_THAT(e.what(), HasSubstr("lock"));
  }
  // Readers are not blocked by the writer (WAL), and do not see its rows yet.
  EXPECT_TRUE(b.sessions().empty());
  tx.commit();
  EXPECT_EQ(b.sessions().size(), 1u);
  b.upsert_session({"b", "/b", {}});
  EXPECT_EQ(a.sessions().size(), 2u);
}

TEST(StoreJobs, ResumeFromTheLastCommittedCursor) {
  const auto path = fresh_dir() / "db.sqlite";
  const nlohmann::json params = {{"seed", 1234}, {"samples_per_image", 2}, {"gamma", {0.5, 2.0}}};
  JobId job;
  testing::SmallSession s;
  // The sample the job writes for frame i (what an augment run would record).
  const auto sample_of_frame = [&](int64_t i) {
    SampleRow r;
    r.source_frame = s.walk_frames[static_cast<size_t>(i)];
    r.source_camera = s.fisheye_left;
    r.job = job;
    r.job_seed = 1234;
    r.sample_index = i;
    r.params = {{"i", i}};
    r.image_path = "samples/" + std::to_string(i) + ".jpg";
    r.width_px = 640;
    r.height_px = 512;
    return std::vector<SampleRow>{r};
  };
  {
    Store store = Store::open(path);
    s = make_small_session(store, 6);
    const JobResume first = store.begin_or_resume_job("augment-walk", params);
    EXPECT_FALSE(first.resumed);
    EXPECT_EQ(first.cursor, 0);
    EXPECT_EQ(first.status, JobStatus::kRunning);
    job = first.id;
    EXPECT_THROW(store.advance_job_cursor(job, 1), std::logic_error);  // outside a transaction
    // Process frames; "crash" while writing frame 3 (its transaction never commits).
    for (int64_t i = first.cursor; i < 6; ++i) {
      Transaction tx = store.transaction();
      store.upsert_samples(sample_of_frame(i));
      if (i == 3) break;  // the process dies here: tx rolls back
      store.advance_job_cursor(job, i + 1);
      tx.commit();
    }
  }
  Store store = Store::open(path);
  // Different params: not the same job.
  try {
    store.begin_or_resume_job("augment-walk", {{"seed", 99}});
    FAIL();
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("different params"));
  }
  const JobResume resumed = store.begin_or_resume_job("augment-walk", params);
  EXPECT_TRUE(resumed.resumed);
  EXPECT_EQ(resumed.id, job);
  EXPECT_EQ(resumed.cursor, 3);
  EXPECT_EQ(store.samples(job).size(), 3u);  // frames 0..2; frame 3's sample rolled back
  for (int64_t i = resumed.cursor; i < 6; ++i) {
    Transaction tx = store.transaction();
    store.upsert_samples(sample_of_frame(i));
    store.advance_job_cursor(job, i + 1);
    tx.commit();
  }
  store.finish_job(job, JobStatus::kDone);
  const auto samples = store.samples(job);
  ASSERT_EQ(samples.size(), 6u);
  for (size_t i = 0; i < 6; ++i) EXPECT_EQ(samples[i].row.sample_index, static_cast<int64_t>(i));
  const JobRow row = store.get_job(job);
  EXPECT_EQ(row.cursor, 6);
  EXPECT_EQ(row.status, JobStatus::kDone);
  EXPECT_EQ(row.params, params);
  EXPECT_EQ(row.started_at.size(), 20u);  // 2026-12-13T18:00:00Z
  const JobResume done = store.begin_or_resume_job("augment-walk", params);
  EXPECT_EQ(done.status, JobStatus::kDone);
  EXPECT_EQ(done.cursor, 6);
  // A failed job resumes as running.
  store.finish_job(job, JobStatus::kFailed, "disk full");
  EXPECT_EQ(store.begin_or_resume_job("augment-walk", params).status, JobStatus::kRunning);
  EXPECT_EQ(store.find_job("augment-walk"), job);
}

}  // namespace
}  // namespace egocap::storage
