#include "lib/replica.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "codec/chunk_codec.h"
#include "codec/quantization.h"

namespace sculpt::client {
namespace {

namespace v1 = sculpt::v1;

// --- builders ------------------------------------------------------------------------------

// A height-field patch over [x0, x0 + 1] x [0, 1], (n + 1)^2 vertices, two triangles per cell,
// counter-clockwise from +z; `bump` changes its heights so that two versions of one chunk
// differ. Why patches: cutting one along a row gives two chunks that share a row of
// vertices, as engine chunks do on their borders.
codec::ChunkData make_patch(std::uint32_t id, float x0, int n, float bump, int row_begin = 0,
                            int row_end = -1) {
  if (row_end < 0) row_end = n;
  codec::ChunkData c;
  c.chunk_id = id;
  for (int j = row_begin; j <= row_end; ++j) {
    for (int i = 0; i <= n; ++i) {
      const float x = x0 + static_cast<float>(i) / n, y = static_cast<float>(j) / n;
      const float z = bump * std::sin(3 * x) * std::cos(2 * y);
      c.positions.insert(c.positions.end(), {x, y, z});
      c.normals.insert(c.normals.end(), {0.0f, 0.0f, 1.0f});
    }
  }
  const auto v = [&](int i, int j) {
    return static_cast<std::uint32_t>((j - row_begin) * (n + 1) + i);
  };
  for (int j = row_begin; j < row_end; ++j) {
    for (int i = 0; i < n; ++i) {
      c.indices.insert(c.indices.end(), {v(i, j), v(i + 1, j), v(i + 1, j + 1)});
      c.indices.insert(c.indices.end(), {v(i, j), v(i + 1, j + 1), v(i, j + 1)});
    }
  }
  return c;
}

// The grid every chunk of these tests is encoded on: the box [-1, 4] x [-1, 2] x [-1, 1].
codec::QuantizationGrid test_grid() {
  const float lo[3] = {-1.0f, -1.0f, -1.0f}, hi[3] = {4.0f, 2.0f, 1.0f};
  return codec::grid_for_bounds(lo, hi, 1.0f);
}

v1::QuantizationGrid to_proto(const codec::QuantizationGrid& g) {
  v1::QuantizationGrid p;
  p.mutable_origin()->set_x(g.origin[0]);
  p.mutable_origin()->set_y(g.origin[1]);
  p.mutable_origin()->set_z(g.origin[2]);
  p.set_range(g.range);
  p.set_position_bits(static_cast<std::uint32_t>(g.position_bits));
  p.set_normal_bits(static_cast<std::uint32_t>(g.normal_bits));
  return p;
}

v1::ChunkUpdate encode(const codec::ChunkData& c, std::uint64_t version) {
  std::string bytes, error;
  EXPECT_TRUE(codec::encode_chunk(c, test_grid(), {}, bytes, &error)) << error;
  v1::ChunkUpdate u;
  u.set_chunk_id(c.chunk_id);
  u.set_version(version);
  u.set_draco(bytes);
  return u;
}

// The checksum a replica holding exactly `updates` must have, computed without the Replica:
// decode each update and feed the codec's own checksum functions.
std::uint64_t independent_checksum(const std::vector<v1::ChunkUpdate>& updates) {
  std::map<std::uint32_t, codec::DecodedChunk> chunks;
  for (const v1::ChunkUpdate& u : updates) {
    codec::DecodedChunk d;
    std::string error;
    EXPECT_TRUE(codec::decode_chunk(u.draco(), d, &error)) << error;
    chunks[u.chunk_id()] = d;
  }
  return codec::replica_checksum(chunks);
}

v1::Snapshot make_snapshot(std::uint64_t seq, const std::vector<v1::ChunkUpdate>& chunks) {
  v1::Snapshot s;
  s.set_seq(seq);
  *s.mutable_grid() = to_proto(test_grid());
  for (const v1::ChunkUpdate& c : chunks) *s.add_chunks() = c;
  s.set_mirror_checksum(independent_checksum(chunks));
  return s;
}

v1::Delta make_delta(std::uint64_t seq, const std::vector<v1::ChunkUpdate>& updates,
                     const std::vector<std::uint32_t>& removed = {}) {
  v1::Delta d;
  d.set_seq(seq);
  for (const v1::ChunkUpdate& u : updates) *d.add_updates() = u;
  for (const std::uint32_t r : removed) d.add_removed_chunks(r);
  return d;
}

// Three chunks: 0 and 1 are the two halves of one patch (sharing row 2), 7 a separate patch.
struct Fixture {
  v1::ChunkUpdate a = encode(make_patch(0, 0.0f, 4, 0.05f, 0, 2), 1);
  v1::ChunkUpdate b = encode(make_patch(1, 0.0f, 4, 0.05f, 2, 4), 2);
  v1::ChunkUpdate c = encode(make_patch(7, 2.0f, 3, 0.02f), 3);
  v1::Snapshot snapshot = make_snapshot(10, {a, b, c});
};

// Everything observable about a replica, to check that a rejected message changed nothing.
struct State {
  bool has_snapshot;
  std::uint64_t seq, checksum;
  std::size_t chunks, faces, points;
  std::map<std::uint32_t, std::uint64_t> versions;
  bool operator==(const State&) const = default;
};

State state_of(const Replica& m) {
  State s{m.has_snapshot(), m.seq(), m.checksum(), m.chunk_count(), m.face_count(),
          m.vertex_count(), {}};
  for (const auto& [id, chunk] : m.chunks()) s.versions[id] = chunk.version;
  return s;
}

Replica replica_with(const v1::Snapshot& snapshot) {
  Replica m;
  std::string error;
  EXPECT_TRUE(m.apply(snapshot, &error)) << error;
  return m;
}

// --- snapshots -------------------------------------------------------------------------------

TEST(ClientReplica, SnapshotChecksumEqualsCodecReplicaChecksum) {
  const Fixture f;
  const Replica m = replica_with(f.snapshot);
  EXPECT_TRUE(m.has_snapshot());
  EXPECT_EQ(m.seq(), 10u);
  EXPECT_EQ(m.chunk_count(), 3u);
  EXPECT_EQ(m.checksum(), independent_checksum({f.a, f.b, f.c}));
  EXPECT_EQ(m.checksum(), f.snapshot.mirror_checksum());
  EXPECT_EQ(m.face_count(), 2u * 4 * 2 + 2u * 4 * 2 + 2u * 3 * 3);
  EXPECT_EQ(m.grid().range(), f.snapshot.grid().range());
  ASSERT_NE(m.find(7), nullptr);
  EXPECT_EQ(m.find(7)->version, 3u);
  EXPECT_EQ(m.find(7)->checksum, codec::geometry_checksum(m.find(7)->geometry));
  EXPECT_EQ(m.find(3), nullptr);
}

TEST(ClientReplica, SnapshotReplacesEverything) {
  const Fixture f;
  Replica m = replica_with(f.snapshot);
  // note: a later snapshot may carry an older seq (a resume from a checkpoint); it still wins
  const v1::Snapshot second = make_snapshot(4, {f.c});
  std::string error;
  ASSERT_TRUE(m.apply(second, &error)) << error;
  EXPECT_EQ(m.seq(), 4u);
  EXPECT_EQ(m.chunk_count(), 1u);
  EXPECT_EQ(m.checksum(), independent_checksum({f.c}));
}

TEST(ClientReplica, SnapshotWithWrongChecksumIsRejected) {
  const Fixture f;
  Replica m = replica_with(f.snapshot);
  const State before = state_of(m);
  v1::Snapshot bad = make_snapshot(20, {f.a});
  bad.set_mirror_checksum(bad.mirror_checksum() ^ 1);
  std::string error;
  EXPECT_FALSE(m.apply(bad, &error));
  EXPECT_NE(error.find("checksum"), std::string::npos) << error;
  EXPECT_EQ(state_of(m), before);
}

TEST(ClientReplica, SnapshotWithInvalidGridOrDuplicateChunkIsRejected) {
  const Fixture f;
  Replica m;
  std::string error;
  v1::Snapshot bad_grid = f.snapshot;
  bad_grid.mutable_grid()->set_range(0.0f);
  EXPECT_FALSE(m.apply(bad_grid, &error));
  EXPECT_NE(error.find("grid"), std::string::npos) << error;
  bad_grid.mutable_grid()->set_range(NAN);
  EXPECT_FALSE(m.apply(bad_grid, &error));
  v1::Snapshot dup = make_snapshot(3, {f.a, f.c});
  *dup.add_chunks() = f.a;
  EXPECT_FALSE(m.apply(dup, &error));
  EXPECT_NE(error.find("twice"), std::string::npos) << error;
  EXPECT_FALSE(m.has_snapshot());
  EXPECT_EQ(m.chunk_count(), 0u);
}

TEST(ClientReplica, EmptySnapshotIsAnEmptyReplica) {
  Replica m = replica_with(make_snapshot(0, {}));
  EXPECT_TRUE(m.has_snapshot());
  EXPECT_EQ(m.chunk_count(), 0u);
  EXPECT_EQ(m.checksum(), codec::replica_checksum(std::map<std::uint32_t, std::uint64_t>{}));
}

// --- deltas --------------------------------------------------------------------------------

TEST(ClientReplica, DeltaReplacesAddsAndRemovesChunks) {
  const Fixture f;
  Replica m = replica_with(f.snapshot);
  const v1::ChunkUpdate a2 = encode(make_patch(0, 0.0f, 4, 0.09f, 0, 2), 11);
  const v1::ChunkUpdate d = encode(make_patch(5, 2.0f, 2, 0.01f), 12);
  std::string error;
  ASSERT_TRUE(m.apply(make_delta(15, {a2, d}, {1}), &error)) << error;
  EXPECT_EQ(m.seq(), 15u);
  EXPECT_EQ(m.chunk_count(), 3u);  // 0 (new), 5 (added), 7; 1 removed
  EXPECT_EQ(m.find(1), nullptr);
  EXPECT_EQ(m.find(0)->version, 11u);
  EXPECT_EQ(m.find(5)->version, 12u);
  EXPECT_EQ(m.find(7)->version, 3u);
  EXPECT_EQ(m.checksum(), independent_checksum({a2, d, f.c}));
  EXPECT_NE(m.checksum(), f.snapshot.mirror_checksum());
  EXPECT_EQ(m.face_count(), 2u * 4 * 2 + 2u * 2 * 2 + 2u * 3 * 3);
  // the totals are kept per delta, not recounted: they must equal a count of what is held
  std::size_t points = 0;
  for (const auto& [id, chunk] : m.chunks()) points += chunk.geometry.positions.size() / 3;
  EXPECT_EQ(m.vertex_count(), points);
  EXPECT_EQ(m.encoded_bytes(), a2.draco().size() + d.draco().size() + f.c.draco().size());
  ASSERT_TRUE(m.apply(make_delta(16, {}, {0, 5, 7}), &error)) << error;
  EXPECT_EQ(m.face_count(), 0u);
  EXPECT_EQ(m.vertex_count(), 0u);
  EXPECT_EQ(m.encoded_bytes(), 0u);
}

TEST(ClientReplica, DeltaWithoutUpdatesAdvancesSeq) {
  const Fixture f;
  Replica m = replica_with(f.snapshot);
  std::string error;
  ASSERT_TRUE(m.apply(make_delta(11, {}), &error)) << error;
  EXPECT_EQ(m.seq(), 11u);
  EXPECT_EQ(m.checksum(), f.snapshot.mirror_checksum());
}

TEST(ClientReplica, SeqIsMonotonic) {
  const Fixture f;
  Replica m = replica_with(f.snapshot);
  std::string error;
  const State before = state_of(m);
  const v1::ChunkUpdate c2 = encode(make_patch(7, 2.0f, 3, 0.03f), 20);
  EXPECT_FALSE(m.apply(make_delta(9, {c2}), &error));
  EXPECT_NE(error.find("backwards"), std::string::npos) << error;
  EXPECT_EQ(state_of(m), before);
  // the same seq again is allowed (a resume delta of a session that did not move)
  ASSERT_TRUE(m.apply(make_delta(10, {}), &error)) << error;
  ASSERT_TRUE(m.apply(make_delta(12, {c2}), &error)) << error;
  EXPECT_EQ(m.seq(), 12u);
}

TEST(ClientReplica, StaleChunkVersionIsRejectedAndReplicaUnchanged) {
  const Fixture f;
  Replica m = replica_with(f.snapshot);
  const State before = state_of(m);
  std::string error;
  // why: the first update is good; the whole delta must still be refused, none of it applied
  const v1::ChunkUpdate good = encode(make_patch(0, 0.0f, 4, 0.07f, 0, 2), 30);
  const v1::ChunkUpdate same = encode(make_patch(7, 2.0f, 3, 0.04f), 3);         // equal version
  const v1::ChunkUpdate older = encode(make_patch(1, 0.0f, 4, 0.04f, 2, 4), 1);  // older
  for (const v1::ChunkUpdate& stale : {same, older}) {
    EXPECT_FALSE(m.apply(make_delta(11, {good, stale}, {5}), &error));
    EXPECT_NE(error.find("stale chunk version"), std::string::npos) << error;
    EXPECT_EQ(state_of(m), before);
  }
}

TEST(ClientReplica, MalformedDracoIsRejectedAndReplicaUnchanged) {
  const Fixture f;
  Replica m = replica_with(f.snapshot);
  const State before = state_of(m);
  const v1::ChunkUpdate good = encode(make_patch(0, 0.0f, 4, 0.07f, 0, 2), 30);
  std::vector<std::string> bad_bytes = {"", "DRACO", std::string(64, '\xff'),
                                        good.draco().substr(0, good.draco().size() / 2)};
  for (std::size_t cut = 1; cut < good.draco().size(); cut += 7) {
    bad_bytes.push_back(good.draco().substr(0, cut));
  }
  std::string error;
  for (const std::string& bytes : bad_bytes) {
    v1::ChunkUpdate bad;
    bad.set_chunk_id(7);
    bad.set_version(31);
    bad.set_draco(bytes);
    EXPECT_FALSE(m.apply(make_delta(11, {good, bad}, {1}), &error)) << bytes.size() << " bytes";
    EXPECT_EQ(state_of(m), before);
    // a snapshot with that chunk is refused as a whole, too
    v1::Snapshot s = f.snapshot;
    *s.add_chunks() = bad;
    s.mutable_chunks(3)->set_chunk_id(9);
    EXPECT_FALSE(m.apply(s, &error));
    EXPECT_EQ(state_of(m), before);
  }
}

TEST(ClientReplica, DeltaBeforeSnapshotIsRejected) {
  const Fixture f;
  Replica m;
  std::string error;
  EXPECT_FALSE(m.apply(make_delta(1, {f.a}), &error));
  EXPECT_NE(error.find("no snapshot"), std::string::npos) << error;
  EXPECT_FALSE(m.has_snapshot());
  EXPECT_EQ(m.chunk_count(), 0u);
}

TEST(ClientReplica, DuplicateOrContradictoryUpdatesAreRejected) {
  const Fixture f;
  Replica m = replica_with(f.snapshot);
  const State before = state_of(m);
  const v1::ChunkUpdate a2 = encode(make_patch(0, 0.0f, 4, 0.09f, 0, 2), 11);
  v1::ChunkUpdate a3 = a2;
  a3.set_version(12);
  std::string error;
  EXPECT_FALSE(m.apply(make_delta(12, {a2, a3}), &error));
  EXPECT_NE(error.find("twice"), std::string::npos) << error;
  EXPECT_FALSE(m.apply(make_delta(12, {a2}, {0}), &error));
  EXPECT_NE(error.find("both updated and removed"), std::string::npos) << error;
  EXPECT_EQ(state_of(m), before);
}

TEST(ClientReplica, RemovingAnUnknownChunkIsIgnored) {
  const Fixture f;
  Replica m = replica_with(f.snapshot);
  std::string error;
  ASSERT_TRUE(m.apply(make_delta(11, {}, {42}), &error)) << error;
  EXPECT_EQ(m.chunk_count(), 3u);
  EXPECT_EQ(m.checksum(), f.snapshot.mirror_checksum());
}

TEST(ClientReplica, ServerMessageDispatch) {
  const Fixture f;
  Replica m;
  std::string error;
  v1::ServerMessage ack;
  ack.mutable_ack()->set_seq(5);
  EXPECT_TRUE(m.apply(ack, &error));
  EXPECT_FALSE(m.has_snapshot());
  v1::ServerMessage snap;
  *snap.mutable_snapshot() = f.snapshot;
  ASSERT_TRUE(m.apply(snap, &error)) << error;
  v1::ServerMessage delta;
  *delta.mutable_delta() = make_delta(13, {}, {7});
  ASSERT_TRUE(m.apply(delta, &error)) << error;
  EXPECT_EQ(m.seq(), 13u);
  EXPECT_EQ(m.chunk_count(), 2u);
}

// --- flat arrays ----------------------------------------------------------------------------

TEST(ClientReplica, WeldedMeshMergesSharedBorderPoints) {
  // why: chunks 0 and 1 share the five vertices of row 2; on one grid they decode to the same
  // bits, so welding gives back exactly the patch's 25 vertices
  const Fixture f;
  const Replica m = replica_with(make_snapshot(1, {f.a, f.b}));
  const MeshArrays indexed = m.indexed_mesh();
  const MeshArrays welded = m.welded_mesh();
  EXPECT_EQ(indexed.indices.size(), 3 * m.face_count());
  EXPECT_EQ(indexed.positions.size(), 3 * m.vertex_count());
  EXPECT_EQ(indexed.normals.size(), indexed.positions.size());
  EXPECT_EQ(welded.indices.size(), 3 * m.face_count());
  EXPECT_EQ(welded.positions.size() / 3, 25u);
  EXPECT_EQ(welded.normals.size(), welded.positions.size());
  for (const std::uint32_t i : welded.indices) ASSERT_LT(i, welded.positions.size() / 3);
  const std::vector<float> corners = m.corner_positions();
  ASSERT_EQ(corners.size(), 9 * m.face_count());
  // the corners are the indexed mesh's triangles, in the same order
  for (std::size_t k = 0; k < indexed.indices.size(); ++k) {
    for (int a = 0; a < 3; ++a) {
      EXPECT_EQ(corners[3 * k + a], indexed.positions[3 * indexed.indices[k] + a]);
    }
  }
}

TEST(ClientReplica, ClearForgetsEverything) {
  const Fixture f;
  Replica m = replica_with(f.snapshot);
  m.clear();
  EXPECT_FALSE(m.has_snapshot());
  EXPECT_EQ(m.seq(), 0u);
  EXPECT_EQ(m.chunk_count(), 0u);
  EXPECT_EQ(m.face_count(), 0u);
}

}  // namespace
}  // namespace sculpt::client
