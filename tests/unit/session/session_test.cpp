// The session layer against a real store in a temporary directory: events in arrival
// order, acks after the log, deltas a replica can follow to the session's checksum,
// determinism against the engine alone, restore (log replay and checkpoints), refusals
// that change nothing, and the bounded outbox of a recipient that never reads.

#include "session/session.h"

#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <future>
#include <map>
#include <thread>

#include "adapter/base_mesh.h"
#include "adapter/events.h"
#include "codec/chunk_codec.h"
#include "engine/mesh/primitives.h"
#include "net/status.h"
#include "session/registry.h"
#include "store/session_store.h"
#include "support/failing_store.h"
#include "support/temp_dir.h"

namespace sculpt::session {
namespace {

namespace fs = std::filesystem;
using test::TempDir;

// A client's copy of the mesh, from snapshots and deltas (what client/ does, minimally).
struct TestReplica {
  std::map<std::uint32_t, std::uint64_t> checksums;
  std::map<std::uint32_t, std::uint64_t> versions;
  std::uint64_t seq = 0;
  int snapshots = 0;
  std::vector<v1::Ack> acks;
  std::vector<v1::EventError> errors;
  std::vector<std::uint64_t> dabs;
  std::optional<v1::Presence> presence;
  std::optional<v1::Joined> joined;

  void put(const v1::ChunkUpdate& u) {
    codec::DecodedChunk decoded;
    std::string error;
    ASSERT_TRUE(codec::decode_chunk(u.draco(), decoded, &error)) << error;
    checksums[u.chunk_id()] = codec::geometry_checksum(decoded);
    if (versions.count(u.chunk_id())) {
      EXPECT_GT(u.version(), versions[u.chunk_id()]) << "chunk versions only grow";
    }
    versions[u.chunk_id()] = u.version();
  }
  void apply(const v1::ServerMessage& m) {
    switch (m.message_case()) {
      case v1::ServerMessage::kSnapshot:
        checksums.clear();
        versions.clear();
        for (const auto& c : m.snapshot().chunks()) put(c);
        seq = m.snapshot().seq();
        ++snapshots;
        EXPECT_EQ(codec::replica_checksum(checksums), m.snapshot().mirror_checksum());
        break;
      case v1::ServerMessage::kDelta:
        for (const auto& c : m.delta().updates()) put(c);
        for (std::uint32_t id : m.delta().removed_chunks()) {
          checksums.erase(id);
          versions.erase(id);
        }
        EXPECT_GE(m.delta().seq(), seq);
        seq = m.delta().seq();
        dabs.insert(dabs.end(), m.delta().dabs().begin(), m.delta().dabs().end());
        break;
      case v1::ServerMessage::kAck:
        acks.push_back(m.ack());
        break;
      case v1::ServerMessage::kError:
        errors.push_back(m.error());
        break;
      case v1::ServerMessage::kPresence:
        presence = m.presence();
        break;
      case v1::ServerMessage::kJoined:
        joined = m.joined();
        break;
      default:
        ADD_FAILURE() << "empty server message";
    }
  }
  void drain(Participant& p) {
    std::vector<v1::ServerMessage> batch;
    while (p.outbox().take(batch, net::wire_code)) {
      for (const auto& m : batch) apply(m);
      batch.clear();
    }
  }
  std::uint64_t checksum() const { return codec::replica_checksum(checksums); }
};

v1::SessionInfo describe(Session& s) {
  std::promise<v1::SessionInfo> p;
  s.describe([&](v1::SessionInfo info) { p.set_value(std::move(info)); });
  return p.get_future().get();
}

// Parses without validating (the bad-input cases must reach the session).
v1::ClientMessage event_message(const std::string& json, std::uint64_t client_seq) {
  v1::ClientMessage m;
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(json, m.mutable_event()).ok()) << json;
  m.set_client_seq(client_seq);
  return m;
}

std::string begin_json(float radius = 0.15f) {
  return R"({"begin":{"brush":{"tool":"BRUSH_TOOL_DRAW","radius":)" + std::to_string(radius) +
         R"(,"strength":0.5,"detailMode":"DETAIL_MODE_CONSTANT","detailSize":0.03}}})";
}

// A dab on the unit sphere at longitude `i` degrees-ish, latitude `lat`.
std::string dab_json(int i, float lat = 0.3f, std::uint64_t client_seq = 0) {
  const float lon = 0.05f * static_cast<float>(i);
  const float x = std::cos(lat) * std::cos(lon), y = std::cos(lat) * std::sin(lon),
              z = std::sin(lat);
  char buf[256];
  std::snprintf(buf, sizeof buf,
                R"({"dab":{"point":{"position":{"x":%.6f,"y":%.6f,"z":%.6f},)"
                R"("normal":{"x":%.6f,"y":%.6f,"z":%.6f}},"clientSeq":"%llu"}})",
                x, y, z, x, y, z, static_cast<unsigned long long>(client_seq));
  return buf;
}

RegistryOptions registry_options(const fs::path& dir) {
  RegistryOptions o;
  o.store = dir.string();
  o.threads = 2;
  o.tick_hz = 200;
  // note: these tests are not about budgets (work_budget_test, HostileBudget are): a budget
  // no stroke here reaches, also under the sanitizers where every dab takes ~10x longer
  o.session.work.engine_ms_per_second = 1e6;
  o.session.work.burst_ms = 1e6;
  return o;
}

// A new session's id (CreateSession), EXPECTing success.
std::string create_id(SessionRegistry& r, const std::string& primitive) {
  v1::CreateSessionRequest req;
  req.set_name("test");
  req.mutable_base()->set_primitive(primitive);
  v1::SessionInfo info;
  const engine::Status s = r.create(req, &info);
  EXPECT_TRUE(s.is_ok()) << s.message();
  return info.session_id();
}

std::shared_ptr<Session> create_session(SessionRegistry& r, const std::string& primitive) {
  return r.find(create_id(r, primitive));
}

// The engine alone, fed the same events with the same stroke key.
std::uint64_t offline_fingerprint(const std::string& primitive,
                                  const std::vector<std::string>& events, std::uint32_t key) {
  engine::TriMesh base;
  EXPECT_TRUE(adapter::build_primitive_mesh(primitive, 1u << 24, base).is_ok());
  engine::Sculptor s{engine::AdaptiveMesh(std::move(base))};
  for (const std::string& json : events) {
    v1::StrokeEvent e;
    EXPECT_TRUE(adapter::parse_stroke_line(json, e).is_ok());
    if (e.has_begin()) {
      engine::BrushSettings b;
      EXPECT_TRUE(adapter::to_engine(e.begin(), b).is_ok());
      EXPECT_TRUE(s.begin_stroke(b, key).is_ok());
    } else if (e.has_dab()) {
      engine::Dab d;
      EXPECT_TRUE(adapter::to_engine(e.dab(), d).is_ok());
      EXPECT_TRUE(s.dab(d, nullptr, key).is_ok());
    } else if (e.has_end()) {
      EXPECT_TRUE(s.end_stroke(key).is_ok());
    } else if (e.has_undo()) {
      EXPECT_TRUE(s.undo().is_ok());
    }
  }
  return s.mesh().fingerprint();
}

std::vector<std::string> stroke_events(int dabs, float lat = 0.3f) {
  std::vector<std::string> ev{begin_json()};
  for (int i = 0; i < dabs; ++i) ev.push_back(dab_json(i, lat, static_cast<std::uint64_t>(i + 1)));
  ev.push_back(R"({"end":{}})");
  return ev;
}

// A new icosphere:3 session of `registry` where one participant, "ana", submits `events`
// (client numbers from 100) in a burst; `replica` gets everything she received by the time
// GetSession answers, and GetSession's answer is returned.
v1::SessionInfo submit_and_describe(SessionRegistry& registry,
                                    const std::vector<std::string>& events, TestReplica& replica) {
  auto session = create_session(registry, "icosphere:3");
  if (!session) {
    ADD_FAILURE() << "no session";
    return {};
  }
  auto p = session->join("ana", 0, false);
  for (std::size_t i = 0; i < events.size(); ++i)
    session->submit(p, event_message(events[i], 100 + i));
  const v1::SessionInfo info = describe(*session);
  replica.drain(*p);
  return info;
}

TEST(Session, EventsAreAckedInOrderAndTheReplicaMatchesTheSession) {
  TempDir dir;
  auto registry = SessionRegistry::open(registry_options(dir.path()), nullptr, nullptr);
  ASSERT_TRUE(registry);
  const auto events = stroke_events(40);
  TestReplica replica;
  const v1::SessionInfo info = submit_and_describe(*registry, events, replica);
  ASSERT_TRUE(replica.joined.has_value());
  EXPECT_EQ(replica.joined->participant_id(), 1u);
  EXPECT_EQ(replica.snapshots, 1);
  EXPECT_TRUE(replica.errors.empty());
  ASSERT_EQ(replica.acks.size(), events.size());
  for (std::size_t i = 0; i < events.size(); ++i) {
    EXPECT_EQ(replica.acks[i].seq(), i + 1);
    EXPECT_EQ(replica.acks[i].client_seq(), 100 + i);
  }
  EXPECT_EQ(info.seq(), events.size());
  EXPECT_EQ(replica.seq, info.seq());
  EXPECT_EQ(replica.checksum(), info.mirror_checksum());
  EXPECT_GT(info.faces(), 1280u);  // refined under the stroke
  // every own dab is named in some delta, once
  std::vector<std::uint64_t> expected;
  for (int i = 0; i < 40; ++i) expected.push_back(static_cast<std::uint64_t>(i + 1));
  EXPECT_EQ(replica.dabs, expected);
  ASSERT_TRUE(replica.presence.has_value());
  ASSERT_EQ(replica.presence->participants_size(), 1);
  EXPECT_EQ(replica.presence->participants(0).display_name(), "ana");
  // the engine alone, same events, same stroke key: the same mesh, bit for bit
  EXPECT_EQ(info.mesh_fingerprint(), offline_fingerprint("icosphere:3", events, 1));
}

// A flush's encoding runs on the pool while the strand goes on. With one worker thread and
// a burst of events, a busy strand flushes every tick period (here 5 ms) and checkpoints
// every 7 events: each checkpoint's synchronous flush finds the previous flush's encode
// still queued behind the strand itself and must run it rather than wait for it (that wait
// would never end). Everything is still acked and published.
TEST(Session, ASingleWorkerThreadEncodesWhatItWouldOtherwiseWaitFor) {
  TempDir dir;
  RegistryOptions options = registry_options(dir.path());
  options.threads = 1;
  options.session.checkpoint_every = 7;
  auto registry = SessionRegistry::open(options, nullptr, nullptr);
  ASSERT_TRUE(registry);
  const auto events = stroke_events(40);
  TestReplica replica;
  const v1::SessionInfo info = submit_and_describe(*registry, events, replica);
  EXPECT_TRUE(replica.errors.empty());
  ASSERT_EQ(replica.acks.size(), events.size());
  EXPECT_EQ(info.seq(), events.size());
  EXPECT_EQ(replica.seq, info.seq());
  EXPECT_EQ(replica.checksum(), info.mirror_checksum());
}

TEST(Session, RefusedEventsChangeNothingAndSayWhy) {
  TempDir dir;
  auto registry = SessionRegistry::open(registry_options(dir.path()), nullptr, nullptr);
  auto session = create_session(*registry, "icosphere:2");
  auto p = session->join("bo", 0, false);
  const v1::SessionInfo before = describe(*session);
  const std::vector<std::pair<std::string, int>> bad = {
      {dab_json(0), 9},       // dab before begin
      {R"({"end":{}})", 9},   // end without begin
      {R"({"undo":{}})", 9},  // nothing to undo
      {R"({"begin":{"brush":{"tool":"BRUSH_TOOL_DRAW","radius":0,"detailMode":"DETAIL_MODE_CONSTANT","detailSize":0.03}}})",
       3},
      {R"({"begin":{"brush":{"tool":"BRUSH_TOOL_DRAW","radius":1e9,"detailMode":"DETAIL_MODE_CONSTANT","detailSize":0.03}}})",
       3},
      {R"({"begin":{"brush":{"tool":99,"radius":0.1,"detailMode":"DETAIL_MODE_CONSTANT","detailSize":0.03}}})",
       3},
  };
  for (std::size_t i = 0; i < bad.size(); ++i)
    session->submit(p, event_message(bad[i].first, i + 1));
  v1::ClientMessage nan_cursor;
  nan_cursor.mutable_cursor()->mutable_position()->set_x(NAN);
  nan_cursor.set_client_seq(50);
  session->submit(p, nan_cursor);
  v1::ClientMessage empty;
  empty.set_client_seq(51);
  session->submit(p, empty);
  const v1::SessionInfo after = describe(*session);
  TestReplica replica;
  replica.drain(*p);
  EXPECT_TRUE(replica.acks.empty());
  ASSERT_EQ(replica.errors.size(), bad.size() + 2);
  for (std::size_t i = 0; i < bad.size(); ++i) {
    EXPECT_EQ(replica.errors[i].code(), bad[i].second) << bad[i].first;
    EXPECT_EQ(replica.errors[i].client_seq(), i + 1);
    EXPECT_FALSE(replica.errors[i].message().empty());
  }
  EXPECT_EQ(replica.errors[bad.size()].code(), 3);
  EXPECT_EQ(replica.errors[bad.size() + 1].code(), 3);
  EXPECT_EQ(after.seq(), 0u);
  EXPECT_EQ(after.mesh_fingerprint(), before.mesh_fingerprint());
  EXPECT_EQ(after.mirror_checksum(), before.mirror_checksum());
}

TEST(Session, AFloodBeyondTheEventRateIsRefused) {
  TempDir dir;
  RegistryOptions o = registry_options(dir.path());
  o.session.max_events_per_second = 20;
  auto registry = SessionRegistry::open(o, nullptr, nullptr);
  auto session = create_session(*registry, "icosphere:2");
  auto p = session->join("flood", 0, false);
  session->submit(p, event_message(begin_json(), 1));
  for (int i = 0; i < 200; ++i) session->submit(p, event_message(dab_json(i), 2 + i));
  describe(*session);
  TestReplica replica;
  replica.drain(*p);
  // the burst (20) passes; the rest within these few milliseconds is refused
  EXPECT_GE(replica.acks.size(), 20u);
  EXPECT_LT(replica.acks.size(), 40u);
  ASSERT_GT(replica.errors.size(), 150u);
  for (const auto& e : replica.errors) EXPECT_EQ(e.code(), 8);
}

TEST(Session, TwoParticipantsStrokeAtOnceAndBothReplicasMatch) {
  TempDir dir;
  auto registry = SessionRegistry::open(registry_options(dir.path()), nullptr, nullptr);
  auto session = create_session(*registry, "icosphere:3");
  auto a = session->join("a", 0, false);
  auto b = session->join("b", 0, false);
  const auto ea = stroke_events(30, 0.4f), eb = stroke_events(30, -0.5f);
  for (std::size_t i = 0; i < ea.size(); ++i) {
    session->submit(a, event_message(ea[i], i + 1));
    session->submit(b, event_message(eb[i], i + 1));
  }
  const v1::SessionInfo info = describe(*session);
  TestReplica ma, mb;
  ma.drain(*a);
  mb.drain(*b);
  EXPECT_EQ(info.seq(), ea.size() + eb.size());
  EXPECT_EQ(ma.acks.size(), ea.size());
  EXPECT_EQ(mb.acks.size(), eb.size());
  EXPECT_TRUE(ma.errors.empty());
  EXPECT_TRUE(mb.errors.empty());
  EXPECT_EQ(ma.checksum(), info.mirror_checksum());
  EXPECT_EQ(mb.checksum(), info.mirror_checksum());
  EXPECT_EQ(ma.dabs.size(), 30u);  // each names only its own dabs
  EXPECT_EQ(mb.dabs.size(), 30u);
  ASSERT_TRUE(ma.presence.has_value());
  EXPECT_EQ(ma.presence->participants_size(), 2);
}

TEST(Session, ALateJoinerAndAResumeConvergeToTheSameChecksum) {
  TempDir dir;
  auto registry = SessionRegistry::open(registry_options(dir.path()), nullptr, nullptr);
  auto session = create_session(*registry, "icosphere:3");
  auto a = session->join("a", 0, false);
  for (const auto& e : stroke_events(20)) session->submit(a, event_message(e, 0));
  describe(*session);
  TestReplica ma;
  ma.drain(*a);
  const std::uint64_t resume_at = ma.seq;
  session->leave(a);
  // more strokes while `a` is away, by someone else
  auto b = session->join("b", 0, false);
  for (const auto& e : stroke_events(20, -0.3f)) session->submit(b, event_message(e, 0));
  describe(*session);
  // a late joiner: snapshot only
  auto late = session->join("late", 0, false);
  // `a` comes back and resumes: a delta, no snapshot
  auto back = session->join("a", resume_at, false);
  const v1::SessionInfo info = describe(*session);
  TestReplica ml;
  ml.drain(*late);
  EXPECT_EQ(ml.snapshots, 1);
  EXPECT_EQ(ml.checksum(), info.mirror_checksum());
  const int snapshots_before = ma.snapshots;
  ma.drain(*back);
  EXPECT_EQ(ma.snapshots, snapshots_before);
  EXPECT_EQ(ma.seq, info.seq());
  EXPECT_EQ(ma.checksum(), info.mirror_checksum());
}

TEST(Session, ARecipientThatNeverReadsHoldsAtMostOneUpdatePerChunk) {
  TempDir dir;
  auto registry = SessionRegistry::open(registry_options(dir.path()), nullptr, nullptr);
  auto session = create_session(*registry, "icosphere:3");
  auto stalled = session->join("stalled", 0, false);
  auto active = session->join("active", 0, false);
  TestReplica ma;
  std::size_t max_pending = 0;
  for (int round = 0; round < 8; ++round) {
    for (const auto& e : stroke_events(15, 0.2f * static_cast<float>(round % 3)))
      session->submit(active, event_message(e, 0));
    const v1::SessionInfo info = describe(*session);
    ma.drain(*active);
    EXPECT_EQ(ma.checksum(), info.mirror_checksum());
    max_pending = std::max(max_pending, stalled->outbox().pending_chunk_bytes());
  }
  // bound: one snapshot (the join) + one update per chunk; the mesh's encoded size,
  // measured from the active replica's newest state, times two
  const v1::SessionInfo info = describe(*session);
  auto fresh = session->join("fresh", 0, false);
  describe(*session);
  const std::size_t mesh_bytes = fresh->outbox().pending_chunk_bytes();
  EXPECT_LE(stalled->outbox().pending_chunk_bytes(), 2 * mesh_bytes);
  EXPECT_LE(max_pending, 3 * mesh_bytes);
  // and once it reads, it converges
  TestReplica ms;
  ms.drain(*stalled);
  EXPECT_EQ(ms.checksum(), info.mirror_checksum());
}

TEST(Session, RestartReplaysTheLogBitIdentically) {
  TempDir dir;
  std::string id;
  v1::SessionInfo live;
  std::vector<std::string> events = stroke_events(25);
  events.push_back(begin_json());  // left open: the restart ends it
  events.push_back(dab_json(3, -0.2f));
  {
    auto registry = SessionRegistry::open(registry_options(dir.path()), nullptr, nullptr);
    auto session = create_session(*registry, "icosphere:3");
    id = session->id();
    auto p = session->join("a", 0, false);
    for (const auto& e : events) session->submit(p, event_message(e, 0));
    live = describe(*session);
    EXPECT_EQ(live.seq(), events.size());
    // no shutdown(): the registry is dropped as a crash would leave the store (the log
    // is durable at every ack; nothing else is written on the way out but a checkpoint)
  }
  auto registry = SessionRegistry::open(registry_options(dir.path()), nullptr, nullptr);
  ASSERT_TRUE(registry);
  auto session = registry->find(id);
  ASSERT_TRUE(session);
  const v1::SessionInfo restored = describe(*session);
  events.push_back(R"({"end":{}})");
  EXPECT_EQ(restored.mesh_fingerprint(), offline_fingerprint("icosphere:3", events, 1));
  // a client resuming from the seq it had before the crash gets a snapshot: the restored
  // session's grid and chunk versions are its own
  auto back = session->join("a", live.seq(), false);
  const v1::SessionInfo now = describe(*session);
  TestReplica m;
  m.drain(*back);
  EXPECT_EQ(m.snapshots, 1);
  EXPECT_EQ(m.checksum(), now.mirror_checksum());
}

TEST(Session, CheckpointsKeepLiveAndRestoredSessionsIdentical) {
  TempDir dir;
  RegistryOptions o = registry_options(dir.path());
  o.session.checkpoint_every = 30;
  std::string id;
  v1::SessionInfo live;
  {
    auto registry = SessionRegistry::open(o, nullptr, nullptr);
    auto session = create_session(*registry, "icosphere:3");
    id = session->id();
    auto p = session->join("a", 0, false);
    TestReplica m;
    for (int s = 0; s < 4; ++s) {
      for (const auto& e : stroke_events(20, -0.6f + 0.4f * static_cast<float>(s)))
        session->submit(p, event_message(e, 0));
      const v1::SessionInfo info = describe(*session);
      m.drain(*p);
      EXPECT_EQ(m.checksum(), info.mirror_checksum()) << "after stroke " << s;
    }
    EXPECT_GE(m.snapshots, 2);  // the join, then a checkpoint's rebuild
    for (const auto& e : stroke_events(5, 0.9f)) session->submit(p, event_message(e, 0));
    live = describe(*session);
  }
  auto registry = SessionRegistry::open(o, nullptr, nullptr);
  const v1::SessionInfo restored = describe(*registry->find(id));
  EXPECT_EQ(restored.seq(), live.seq());
  EXPECT_EQ(restored.mesh_fingerprint(), live.mesh_fingerprint());
}

// The store refuses an append (here: the session was closed behind the server's back):
// the tick's events are refused with UNAVAILABLE, not acked, and the session is what the
// store holds, so nothing that was acked is contradicted and nothing unacked survives.
TEST(Session, AFailedLogAppendRefusesTheTicksEventsAndReloadsWhatIsDurable) {
  TempDir dir;
  auto registry = SessionRegistry::open(registry_options(dir.path()), nullptr, nullptr);
  auto session = create_session(*registry, "icosphere:3");
  auto p = session->join("a", 0, false);
  const auto first = stroke_events(10);
  for (std::size_t i = 0; i < first.size(); ++i) session->submit(p, event_message(first[i], i + 1));
  const v1::SessionInfo durable = describe(*session);
  ASSERT_EQ(durable.seq(), first.size());
  {
    std::string error;
    auto other = store::SessionStore::open(dir.path().string(), &error);
    ASSERT_TRUE(other) << error;
    ASSERT_TRUE(other->close_session(session->id()).is_ok());
  }
  const auto second = stroke_events(10, -0.4f);
  for (std::size_t i = 0; i < second.size(); ++i)
    session->submit(p, event_message(second[i], 100 + i));
  const v1::SessionInfo after = describe(*session);
  TestReplica m;
  m.drain(*p);
  EXPECT_EQ(m.acks.size(), first.size());
  for (const auto& a : m.acks) EXPECT_LT(a.client_seq(), 100u);
  ASSERT_FALSE(m.errors.empty());
  // UNAVAILABLE for what was applied but not persisted; once the reload has ended the open
  // stroke, the rest of its dabs are outside a stroke
  EXPECT_EQ(m.errors[0].code(), 14) << m.errors[0].message();
  EXPECT_EQ(m.errors.size(), second.size());
  for (const auto& e : m.errors) {
    EXPECT_TRUE(e.code() == 14 || e.code() == 9) << e.message();
    EXPECT_GE(e.client_seq(), 100u);
  }
  EXPECT_EQ(after.seq(), durable.seq());
  EXPECT_EQ(after.mesh_fingerprint(), durable.mesh_fingerprint());
  EXPECT_EQ(m.checksum(), after.mirror_checksum());  // the reload sent a snapshot
}

TEST(Session, CreateRefusesBadBasesAndCreatesNothing) {
  TempDir dir;
  RegistryOptions o = registry_options(dir.path());
  o.session.max_session_faces = 100'000;
  o.max_upload_bytes = 1000;
  auto registry = SessionRegistry::open(o, nullptr, nullptr);
  const auto create = [&](const v1::CreateSessionRequest& r) {
    v1::SessionInfo info;
    return registry->create(r, &info).code();
  };
  v1::CreateSessionRequest r;
  r.set_name("x");
  r.mutable_base()->set_primitive("sphere:3");
  EXPECT_EQ(create(r), engine::ErrorCode::kInvalidArgument);
  r.mutable_base()->set_primitive("/etc/passwd");
  EXPECT_EQ(create(r), engine::ErrorCode::kInvalidArgument);
  r.mutable_base()->set_primitive("icosphere:7");  // 327,680 faces
  EXPECT_EQ(create(r), engine::ErrorCode::kResourceExhausted);
  r.mutable_base()->mutable_upload()->set_format(v1::UploadedMesh::FORMAT_OBJ);
  r.mutable_base()->mutable_upload()->set_data("v 0 0 0\nv 1 0 0\nf 1 2 3\n");
  EXPECT_EQ(create(r), engine::ErrorCode::kInvalidArgument);
  r.mutable_base()->mutable_upload()->set_data(std::string(2000, ' '));
  EXPECT_EQ(create(r), engine::ErrorCode::kResourceExhausted);
  r.mutable_base()->mutable_upload()->set_format(v1::UploadedMesh::FORMAT_UNSPECIFIED);
  r.mutable_base()->mutable_upload()->set_data("v 0 0 0\n");
  EXPECT_EQ(create(r), engine::ErrorCode::kInvalidArgument);
  r.clear_base();
  EXPECT_EQ(create(r), engine::ErrorCode::kInvalidArgument);
  r.set_name("");
  r.mutable_base()->set_primitive("cube");
  EXPECT_EQ(create(r), engine::ErrorCode::kInvalidArgument);
  r.set_name(std::string(257, 'n'));
  EXPECT_EQ(create(r), engine::ErrorCode::kInvalidArgument);
  EXPECT_EQ(registry->size(), 0u);
  // a good upload works
  r.set_name("tetra");
  r.mutable_base()->mutable_upload()->set_format(v1::UploadedMesh::FORMAT_OBJ);
  r.mutable_base()->mutable_upload()->set_data(
      "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n");
  v1::SessionInfo info;
  const engine::Status s = registry->create(r, &info);
  EXPECT_TRUE(s.is_ok()) << s.message();
  EXPECT_EQ(info.faces(), 4u);
}

// Polls `done` every 10 ms for at most `limit`.
template <class F>
bool eventually(F done, std::chrono::milliseconds limit = std::chrono::milliseconds(5000)) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (!done()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return true;
}

// --- a disk that fails for a moment (a store whose writes fail on command) ----------------

struct DiskFault {
  const char* name;
  store::Status status;  // what SqliteStore says for it
  const char* words;     // what the refusals must say
};

class StoreFaults : public ::testing::TestWithParam<DiskFault> {};

TEST_P(StoreFaults, EveryEventIsAnsweredMeanwhileAndTheSessionGoesOnOnceTheDiskWorks) {
  TempDir dir;
  std::string error;
  auto inner = store::SessionStore::open(dir.str(), &error);
  ASSERT_TRUE(inner) << error;
  auto* disk = new test::FailingStore(std::move(inner));
  auto registry = SessionRegistry::open(
      registry_options(dir.path()), std::unique_ptr<store::SessionStore>(disk), nullptr, &error);
  ASSERT_TRUE(registry) << error;
  auto session = create_session(*registry, "icosphere:3");
  auto p = session->join("ana", 0, false);
  std::map<std::uint64_t, v1::StrokeEvent> sent;  // client_seq -> event
  std::uint64_t client_seq = 1;
  const auto submit = [&](const std::vector<std::string>& events) {
    for (const std::string& json : events) {
      const v1::ClientMessage m = event_message(json, client_seq++);
      sent[m.client_seq()] = m.event();
      session->submit(p, m);
    }
  };
  TestReplica replica;
  submit(stroke_events(8));
  describe(*session);
  replica.drain(*p);
  ASSERT_EQ(replica.acks.size(), sent.size());

  // the disk fails under a live stroke: every event is answered, none acknowledged
  disk->fail_writes(GetParam().status);
  const std::uint64_t first_during = client_seq;
  submit(stroke_events(12, -0.3f));
  const std::uint64_t last_during = client_seq - 1;
  describe(*session);
  EXPECT_TRUE(registry->store_failing());
  const auto answered = [&](std::uint64_t cs) {
    for (const auto& a : replica.acks)
      if (a.client_seq() == cs) return true;
    for (const auto& e : replica.errors)
      if (e.client_seq() == cs) return true;
    return false;
  };
  ASSERT_TRUE(eventually([&] {
    replica.drain(*p);
    for (std::uint64_t cs = first_during; cs <= last_during; ++cs)
      if (!answered(cs)) return false;
    return true;
  })) << "an event sent while the disk failed got no answer";
  for (const auto& a : replica.acks)
    EXPECT_LT(a.client_seq(), first_during) << "acknowledged while failing";
  ASSERT_FALSE(replica.errors.empty());
  EXPECT_EQ(replica.errors.front().code(), 14);
  EXPECT_NE(replica.errors.front().message().find(GetParam().words), std::string::npos)
      << replica.errors.front().message();
  for (const auto& e : replica.errors) EXPECT_TRUE(e.code() == 14 || e.code() == 9) << e.message();

  // the disk works again: a new stroke is acknowledged within a second, the mirror converges
  disk->heal();
  const auto healed = std::chrono::steady_clock::now();
  std::uint64_t acked_after = 0;
  ASSERT_TRUE(eventually(
      [&] {
        const std::uint64_t probe = client_seq;
        submit({begin_json(), dab_json(3, 0.6f), R"({"end":{}})"});
        describe(*session);
        replica.drain(*p);
        for (const auto& a : replica.acks)
          if (a.client_seq() >= probe) acked_after = a.client_seq();
        return acked_after != 0;
      },
      std::chrono::milliseconds(3000)));
  const double recovery_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - healed).count();
  EXPECT_LT(recovery_s, 1.0) << "new events acknowledged " << recovery_s
                             << " s after the disk healed";
  EXPECT_FALSE(registry->store_failing());
  const v1::SessionInfo live = describe(*session);
  replica.drain(*p);
  EXPECT_EQ(replica.seq, live.seq());
  EXPECT_EQ(replica.checksum(), live.mirror_checksum());

  // a restart keeps every acknowledged event, and the log alone gives the restored mesh
  std::map<std::uint64_t, std::uint64_t> acked;  // seq -> client_seq
  for (const auto& a : replica.acks) acked[a.seq()] = a.client_seq();
  const std::string id = session->id();
  session.reset();
  p.reset();
  registry.reset();
  auto store = store::SessionStore::open(dir.str(), &error);
  ASSERT_TRUE(store) << error;
  std::map<std::uint64_t, std::string> log;
  ASSERT_TRUE(store->read_events(id, 0, [&](std::int64_t seq, std::string_view payload) {
    log[static_cast<std::uint64_t>(seq)] = std::string(payload);
    return true;
  }));
  for (const auto& [seq, cs] : acked) {
    ASSERT_TRUE(log.count(seq)) << "acknowledged seq " << seq << " lost";
    v1::LoggedEvent logged;
    ASSERT_TRUE(logged.ParseFromString(log[seq]));
    EXPECT_EQ(logged.event().SerializeAsString(), sent[cs].SerializeAsString()) << "seq " << seq;
  }
  ThreadPool pool(1);
  std::shared_ptr<Session> restored, replayed;
  RegistryOptions o = registry_options(dir.path());
  ASSERT_TRUE(Session::restore(id, *store, pool, o.session, nullptr, &restored));
  ASSERT_TRUE(Session::restore(id, *store, pool, o.session, nullptr, &replayed, 0, true));
  EXPECT_EQ(describe(*restored).mesh_fingerprint(), live.mesh_fingerprint());
  EXPECT_EQ(describe(*replayed).mesh_fingerprint(), live.mesh_fingerprint());
}

INSTANTIATE_TEST_SUITE_P(
    Disk, StoreFaults,
    ::testing::Values(
        DiskFault{"EIO", store::internal_error("store: commit failed: disk I/O error"),
                  "not persisted: store: commit failed: disk I/O error"},
        DiskFault{"ENOSPC", store::resource_exhausted("store: disk full: database or disk is full"),
                  "the disk is full"}),
    [](const ::testing::TestParamInfo<DiskFault>& fault) { return std::string(fault.param.name); });

// --- replicas of a cluster (docs/cluster.md): two registries on one store ----------------

RegistryOptions replica_options(const fs::path& dir, const std::string& id,
                                std::chrono::milliseconds ttl = std::chrono::milliseconds(2000)) {
  RegistryOptions o = registry_options(dir);
  o.ownership.replica_id = id;
  o.ownership.advertise = "127.0.0.1:" + std::to_string(id == "a" ? 1111 : 2222);
  o.ownership.lease_ttl = ttl;
  return o;
}

TEST(Replicas, OneServesASessionAtATimeAndTheOtherNamesIt) {
  TempDir dir;
  auto a = SessionRegistry::open(replica_options(dir.path(), "a"), nullptr, nullptr);
  auto b = SessionRegistry::open(replica_options(dir.path(), "b"), nullptr, nullptr);
  ASSERT_TRUE(a && b);
  const std::string id = create_id(*a, "icosphere:3");
  ASSERT_EQ(a->size(), 0u) << "the creator does not keep it: the proxy picks its replica";
  ASSERT_EQ(b->list().size(), 1u) << "every replica lists the store's sessions";

  const Lookup on_a = a->lookup(id);
  ASSERT_TRUE(on_a.session) << on_a.status.message();
  EXPECT_EQ(on_a.session->lease_epoch(), 1);
  auto p = on_a.session->join("ana", 0, false);
  const auto events = stroke_events(20);
  for (std::size_t i = 0; i < events.size(); ++i)
    on_a.session->submit(p, event_message(events[i], 100 + i));
  const v1::SessionInfo served = describe(*on_a.session);
  EXPECT_EQ(served.seq(), events.size());

  // note: b's asking makes a hand the session over at its next renewal (the next test):
  // asked only once the stroke is in
  const Lookup on_b = b->lookup(id);
  EXPECT_FALSE(on_b.session);
  EXPECT_EQ(on_b.status.code(), engine::ErrorCode::kUnavailable);
  EXPECT_NE(on_b.status.message().find("served by replica a"), std::string::npos)
      << on_b.status.message();
  EXPECT_EQ(on_b.owner_address, "127.0.0.1:1111");
  EXPECT_EQ(b->lookup("nope").status.code(), engine::ErrorCode::kNotFound);

  // a stopping replica (or one handing over) releases what it served: the other takes it
  a->shutdown();
  const Lookup moved = b->lookup(id);
  ASSERT_TRUE(moved.session) << moved.status.message();
  EXPECT_EQ(moved.session->lease_epoch(), 2);
  const v1::SessionInfo after = describe(*moved.session);
  EXPECT_EQ(after.seq(), served.seq());
  EXPECT_EQ(after.mesh_fingerprint(), served.mesh_fingerprint());
}

TEST(Replicas, AReplicaHandsASessionOverWhenAnotherAsksForIt) {
  TempDir dir;
  const auto ttl = std::chrono::milliseconds(400);
  auto a = SessionRegistry::open(replica_options(dir.path(), "a", ttl), nullptr, nullptr);
  auto b = SessionRegistry::open(replica_options(dir.path(), "b", ttl), nullptr, nullptr);
  const std::string id = create_id(*a, "icosphere:2");
  const Lookup on_a = a->lookup(id);
  ASSERT_TRUE(on_a.session);
  auto p = on_a.session->join("ana", 0, false);
  on_a.session->submit(p, event_message(begin_json(), 1));
  on_a.session->submit(p, event_message(dab_json(0), 2));
  on_a.session->submit(p, event_message(R"({"end":{}})", 3));
  const v1::SessionInfo served = describe(*on_a.session);
  // b asks (the proxy sends the session's clients to b now); a sees it at a renewal
  EXPECT_FALSE(b->lookup(id).session);
  std::shared_ptr<Session> on_b;
  ASSERT_TRUE(eventually([&] { return (on_b = b->lookup(id).session) != nullptr; }));
  EXPECT_EQ(on_b->lease_epoch(), 2);
  EXPECT_EQ(describe(*on_b).mesh_fingerprint(), served.mesh_fingerprint());
  // a's participant was told to reconnect
  TestReplica replica;
  ASSERT_TRUE(eventually([&] { return p->outbox().closed(); }));
  replica.drain(*p);
  EXPECT_EQ(replica.acks.size(), 3u);
  EXPECT_EQ(a->size(), 0u);
}

// A replica that lost its lease without knowing (it paused past the expiry, another took
// over): its next append is fenced, nothing of it is stored, its clients hear UNAVAILABLE.
TEST(Replicas, AStaleOwnersAppendIsFencedAndItStopsServing) {
  TempDir dir;
  std::string error;
  auto store = store::SessionStore::open(dir.str(), &error);
  ASSERT_TRUE(store) << error;
  RegistryOptions o = registry_options(dir.path());
  auto creator = SessionRegistry::open(replica_options(dir.path(), "a"), nullptr, nullptr);
  const std::string id = create_id(*creator, "icosphere:2");
  store::Lease lease;
  ASSERT_TRUE(store->acquire_lease(id, "stale", "", 50, &lease));
  ThreadPool pool(1);
  std::shared_ptr<Session> stale;
  ASSERT_TRUE(Session::restore(id, *store, pool, o.session, nullptr, &stale, lease.epoch));
  auto p = stale->join("ana", 0, false);
  stale->submit(p, event_message(begin_json(), 1));
  ASSERT_EQ(describe(*stale).seq(), 1u);
  // the lease expires; another replica takes it
  std::this_thread::sleep_for(std::chrono::milliseconds(80));
  store::Lease taken;
  ASSERT_TRUE(store->acquire_lease(id, "fresh", "", 5000, &taken));
  EXPECT_EQ(taken.epoch, lease.epoch + 1);
  stale->submit(p, event_message(dab_json(0), 2));
  stale->submit(p, event_message(R"({"end":{}})", 3));
  ASSERT_TRUE(eventually([&] { return stale->lost(); }));
  TestReplica replica;
  ASSERT_TRUE(eventually([&] { return p->outbox().closed(); }));
  replica.drain(*p);
  EXPECT_EQ(replica.acks.size(), 1u) << "only the begin was durable under the old epoch";
  ASSERT_FALSE(replica.errors.empty());
  EXPECT_EQ(replica.errors.back().code(), 14);  // UNAVAILABLE
  std::int64_t last = -1;
  ASSERT_TRUE(store->read_events(id, 0, [&](std::int64_t seq, std::string_view) {
    last = seq;
    return true;
  }));
  EXPECT_EQ(last, 1) << "the fenced append stored nothing";
}

TEST(Replicas, TimedCheckpointsAreMarkedInTheLogAndTheLogReplaysToTheLiveMesh) {
  TempDir dir;
  RegistryOptions o = replica_options(dir.path(), "a");
  o.session.checkpoint_interval = std::chrono::milliseconds(1);
  auto a = SessionRegistry::open(o, nullptr, nullptr);
  const std::string id = create_id(*a, "icosphere:3");
  auto session = a->lookup(id).session;
  ASSERT_TRUE(session);
  auto p = session->join("ana", 0, false);
  std::uint64_t client_seq = 1;
  for (int stroke = 0; stroke < 3; ++stroke) {
    for (const std::string& e : stroke_events(6, 0.2f * static_cast<float>(stroke)))
      session->submit(p, event_message(e, client_seq++));
    describe(*session);  // lands the flush; the stroke is closed: a checkpoint is due
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const v1::SessionInfo live = describe(*session);
  a->shutdown();
  std::string error;
  auto store = store::SessionStore::open(dir.str(), &error);
  int markers = 0;
  std::int64_t events = 0;
  ASSERT_TRUE(store->read_events(id, 0, [&](std::int64_t, std::string_view payload) {
    v1::LoggedEvent logged;
    EXPECT_TRUE(logged.ParseFromArray(payload.data(), static_cast<int>(payload.size())));
    EXPECT_EQ(logged.lease_epoch(), 1);
    markers += logged.rebase() ? 1 : 0;
    ++events;
    return true;
  }));
  EXPECT_GE(markers, 2);
  EXPECT_EQ(static_cast<std::uint64_t>(events), live.seq());
  std::optional<store::Checkpoint> checkpoint;
  ASSERT_TRUE(store->latest_checkpoint(id, &checkpoint));
  ASSERT_TRUE(checkpoint.has_value());
  EXPECT_GT(checkpoint->seq, 0);
  // from the newest checkpoint, and from the base through every marker: the live mesh
  ThreadPool pool(1);
  std::shared_ptr<Session> restored, replayed;
  ASSERT_TRUE(Session::restore(id, *store, pool, o.session, nullptr, &restored, 0));
  ASSERT_TRUE(Session::restore(id, *store, pool, o.session, nullptr, &replayed, 0, true));
  EXPECT_EQ(describe(*restored).mesh_fingerprint(), live.mesh_fingerprint());
  EXPECT_EQ(describe(*replayed).mesh_fingerprint(), live.mesh_fingerprint());
}

TEST(Replicas, AnIdleSessionIsReleased) {
  TempDir dir;
  RegistryOptions o = replica_options(dir.path(), "a");
  o.idle_unload = std::chrono::milliseconds(50);
  auto a = SessionRegistry::open(o, nullptr, nullptr);
  auto b = SessionRegistry::open(replica_options(dir.path(), "b"), nullptr, nullptr);
  const std::string id = create_id(*a, "icosphere:1");
  ASSERT_TRUE(a->lookup(id).session);
  ASSERT_TRUE(eventually([&] { return a->size() == 0; }));
  // note: a leaves its table before its log is flushed and its lease released (unload_idle),
  // so b may find the lease still held for a moment
  Lookup on_b;
  ASSERT_TRUE(eventually([&] {
    on_b = b->lookup(id);
    return on_b.session != nullptr;
  })) << on_b.status.message();
  EXPECT_EQ(on_b.session->lease_epoch(), 2);
}

}  // namespace
}  // namespace sculpt::session
