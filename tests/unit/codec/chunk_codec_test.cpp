#include "codec/chunk_codec.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <map>
#include <numeric>
#include <set>
#include <string>
#include <vector>

#include "codec/quantization.h"

namespace sculpt::codec {
namespace {

// --- builders ------------------------------------------------------------------------------

// Deterministic noise in [-1, 1] from an integer (splitmix64): the encoded-size regression
// below must not depend on a standard library's distributions.
float hash_noise(std::uint64_t i) {
  std::uint64_t z = i + 0x9e3779b97f4a7c15ull;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  z ^= z >> 31;
  return static_cast<float>(static_cast<double>(z >> 11) / static_cast<double>(1ull << 53) * 2.0 -
                            1.0);
}

// A height field z = 0.05 sin(3x) cos(2y) + noise over [-0.5, 0.5]^2, (nx + 1) x (ny + 1)
// vertices, two triangles per cell, counter-clockwise seen from +z. Why this patch: it is
// curved and noisy (so prediction cannot make it trivially small), and cutting it along a
// row gives two chunks that share a whole row of vertices, as engine chunks do.
struct Patch {
  int nx = 0, ny = 0;
  std::vector<float> positions, normals;
  std::size_t vertex(int i, int j) const { return static_cast<std::size_t>(j) * (nx + 1) + i; }
};

Patch make_patch(int nx, int ny, float noise = 0.002f) {
  Patch p;
  p.nx = nx;
  p.ny = ny;
  for (int j = 0; j <= ny; ++j) {
    for (int i = 0; i <= nx; ++i) {
      const float x = -0.5f + static_cast<float>(i) / nx, y = -0.5f + static_cast<float>(j) / ny;
      const float z = 0.05f * std::sin(3 * x) * std::cos(2 * y) +
                      noise * hash_noise(static_cast<std::uint64_t>(p.vertex(i, j)));
      p.positions.insert(p.positions.end(), {x, y, z});
      const float dx = 0.15f * std::cos(3 * x) * std::cos(2 * y);
      const float dy = -0.1f * std::sin(3 * x) * std::sin(2 * y);
      const float len = std::sqrt(dx * dx + dy * dy + 1);
      p.normals.insert(p.normals.end(), {-dx / len, -dy / len, 1 / len});
    }
  }
  return p;
}

// The chunk of cell rows [row_begin, row_end): vertex rows row_begin..row_end, reindexed
// from 0. `global_ids` receives the patch vertex index of each chunk vertex.
ChunkData make_chunk(const Patch& p, int row_begin, int row_end, std::uint32_t chunk_id,
                     std::vector<std::size_t>* global_ids = nullptr) {
  ChunkData c;
  c.chunk_id = chunk_id;
  c.version = 1;
  std::vector<std::size_t> ids;
  for (int j = row_begin; j <= row_end; ++j) {
    for (int i = 0; i <= p.nx; ++i) {
      const std::size_t g = p.vertex(i, j);
      ids.push_back(g);
      c.positions.insert(c.positions.end(), &p.positions[3 * g], &p.positions[3 * g] + 3);
      c.normals.insert(c.normals.end(), &p.normals[3 * g], &p.normals[3 * g] + 3);
    }
  }
  const auto local = [&](int i, int j) {
    return static_cast<std::uint32_t>((j - row_begin) * (p.nx + 1) + i);
  };
  for (int j = row_begin; j < row_end; ++j) {
    for (int i = 0; i < p.nx; ++i) {
      c.indices.insert(c.indices.end(), {local(i, j), local(i + 1, j), local(i + 1, j + 1)});
      c.indices.insert(c.indices.end(), {local(i, j), local(i + 1, j + 1), local(i, j + 1)});
    }
  }
  if (global_ids) *global_ids = ids;
  return c;
}

QuantizationGrid grid_for(const Patch& p) {
  float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  for (std::size_t i = 0; i < p.positions.size(); ++i) {
    lo[i % 3] = std::min(lo[i % 3], p.positions[i]);
    hi[i % 3] = std::max(hi[i % 3], p.positions[i]);
  }
  return grid_for_bounds(lo, hi);
}

std::string encode_or_die(const ChunkData& c, const QuantizationGrid& grid, int speed = 7) {
  std::string bytes, error;
  EncodeOptions options;
  options.speed = speed;
  EXPECT_TRUE(encode_chunk(c, grid, options, bytes, &error)) << error;
  return bytes;
}

DecodedChunk decode_or_die(const std::string& bytes) {
  DecodedChunk d;
  std::string error;
  EXPECT_TRUE(decode_chunk(bytes, d, &error)) << error;
  return d;
}

double distance(const float* a, const float* b) {
  const double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

// For each decoded point, the index of the nearest input vertex (brute force: the chunks
// here are small). Grid spacing is far above the quantization step, so nearest is unique.
std::vector<std::size_t> match_points(const DecodedChunk& d, const std::vector<float>& input) {
  std::vector<std::size_t> match(d.positions.size() / 3);
  for (std::size_t i = 0; i < match.size(); ++i) {
    double best = INFINITY;
    for (std::size_t k = 0; k < input.size() / 3; ++k) {
      const double dist = distance(&d.positions[3 * i], &input[3 * k]);
      if (dist < best) {
        best = dist;
        match[i] = k;
      }
    }
  }
  return match;
}

// A triangle as its smallest rotation, so that the same oriented triangle compares equal.
std::array<std::uint32_t, 3> canonical(std::uint32_t a, std::uint32_t b, std::uint32_t c) {
  return std::min({std::array{a, b, c}, std::array{b, c, a}, std::array{c, a, b}});
}

std::set<std::array<std::uint32_t, 3>> triangle_set(
    const std::vector<std::uint32_t>& indices, const std::vector<std::size_t>* remap = nullptr) {
  std::set<std::array<std::uint32_t, 3>> out;
  for (std::size_t f = 0; f + 2 < indices.size(); f += 3) {
    std::uint32_t v[3];
    for (int k = 0; k < 3; ++k) {
      v[k] = remap ? static_cast<std::uint32_t>((*remap)[indices[f + k]]) : indices[f + k];
    }
    out.insert(canonical(v[0], v[1], v[2]));
  }
  return out;
}

// Tolerance on a decoded position: half a step per axis (sqrt(3) * step / 2 in distance),
// plus float rounding of values of magnitude ~1.
double position_tolerance(const QuantizationGrid& grid) { return max_position_error(grid) + 1e-6; }

// Octahedral quantization with b bits puts normals on a grid of spacing 2 / (2^b - 2) in the
// octahedron's square. Measured over a sphere of directions (speeds 0, 7, 10): the worst
// decoded normal is 1.7 to 2.0 spacings away (8 bits 1.5e-2, 10 bits 3.7e-3, 12 bits
// 8.5e-4); the tolerance is 2.5 spacings, 4.9e-3 at 10 bits.
double normal_tolerance(const QuantizationGrid& grid) {
  return 2.5 * 2.0 / (std::ldexp(1.0, grid.normal_bits) - 2.0);
}

// --- quantization grid ------------------------------------------------------------------------

TEST(CodecQuantization, StepIsRangeOverTwoToTheBitsMinusOne) {
  QuantizationGrid g;
  g.range = 2.2f;
  g.position_bits = 14;
  EXPECT_DOUBLE_EQ(position_step(g), static_cast<double>(2.2f) / 16383.0);
  EXPECT_NEAR(max_position_error(g), 1.163e-4, 1e-7);  // sqrt(3) step / 2 (measured: 1.13e-4)
}

TEST(CodecQuantization, GridForBoundsIsACentredCubeWithHeadroom) {
  const float lo[3] = {-1.0f, 0.0f, 2.0f}, hi[3] = {1.0f, 0.5f, 2.25f};
  const QuantizationGrid g = grid_for_bounds(lo, hi);
  ASSERT_TRUE(is_valid(g));
  EXPECT_NEAR(g.range, 4.0f, 1e-5f);  // 2x the largest extent (x: 2)
  EXPECT_NEAR(g.origin[0], -2.0f, 1e-5f);
  EXPECT_NEAR(g.origin[1] + 0.5f * g.range, 0.25f, 1e-5f);  // centred on y
  EXPECT_NEAR(g.origin[2] + 0.5f * g.range, 2.125f, 1e-5f);
  EXPECT_TRUE(contains(g, lo[0], lo[1], lo[2]));
  EXPECT_TRUE(contains(g, hi[0], hi[1], hi[2]));
  EXPECT_TRUE(contains(g, 1.9f, 2.0f, 0.2f));  // the headroom: a grown shape still fits
  EXPECT_FALSE(contains(g, 2.1f, 0.0f, 2.0f));
}

TEST(CodecQuantization, DegenerateBoundsGetTheMinimumRange) {
  // why: a single point (or an empty chunk's bounds) has extent 0; the cube must not
  const float p[3] = {3.0f, 3.0f, 3.0f};
  const QuantizationGrid g = grid_for_bounds(p, p);
  ASSERT_TRUE(is_valid(g));
  EXPECT_GT(g.range, 0.0f);
  EXPECT_TRUE(contains(g, 3.0f, 3.0f, 3.0f));
}

TEST(CodecQuantization, ContainsRejectsNonFiniteAndInvalidGridsAreDetected) {
  QuantizationGrid g;
  EXPECT_TRUE(contains(g, 0.0f, 0.5f, 1.0f));  // closed on both ends
  EXPECT_FALSE(contains(g, NAN, 0.5f, 0.5f));
  EXPECT_FALSE(contains(g, 0.5f, INFINITY, 0.5f));
  EXPECT_FALSE(contains(g, 0.5f, 0.5f, -1e-3f));
  EXPECT_TRUE(is_valid(g));
  QuantizationGrid bad = g;
  bad.range = 0.0f;
  EXPECT_FALSE(is_valid(bad));
  bad = g;
  bad.origin[1] = NAN;
  EXPECT_FALSE(is_valid(bad));
  bad = g;
  bad.position_bits = 31;
  EXPECT_FALSE(is_valid(bad));
  bad = g;
  bad.normal_bits = 1;
  EXPECT_FALSE(is_valid(bad));
}

// --- round trip -------------------------------------------------------------------------------

TEST(ChunkCodecRoundTrip, PreservesTrianglesPositionsAndNormals) {
  const Patch patch = make_patch(20, 20);
  const QuantizationGrid grid = grid_for(patch);
  const ChunkData chunk = make_chunk(patch, 0, 20, 1);
  for (const int speed : {0, 7, 10}) {
    SCOPED_TRACE("speed " + std::to_string(speed));
    const DecodedChunk d = decode_or_die(encode_or_die(chunk, grid, speed));
    // every vertex is used and the patch is a manifold disc: counts are kept
    ASSERT_EQ(d.indices.size(), chunk.indices.size());
    ASSERT_EQ(d.positions.size(), chunk.positions.size());
    ASSERT_EQ(d.normals.size(), chunk.normals.size());

    const std::vector<std::size_t> match = match_points(d, chunk.positions);
    double worst_position = 0, worst_normal = 0;
    for (std::size_t i = 0; i < match.size(); ++i) {
      worst_position =
          std::max(worst_position, distance(&d.positions[3 * i], &chunk.positions[3 * match[i]]));
      worst_normal =
          std::max(worst_normal, distance(&d.normals[3 * i], &chunk.normals[3 * match[i]]));
    }
    EXPECT_LE(worst_position, position_tolerance(grid));
    EXPECT_LE(worst_normal, normal_tolerance(grid));
    // a bijection: no two decoded points claim the same input vertex
    EXPECT_EQ(std::set<std::size_t>(match.begin(), match.end()).size(), match.size());
    // the same oriented triangles, in whatever order
    EXPECT_EQ(triangle_set(d.indices, &match), triangle_set(chunk.indices));
  }
}

TEST(ChunkCodecRoundTrip, NormalsInEveryDirectionStayWithinTolerance) {
  // why: the patch's own normals all point near +z, one face of the octahedron; sculpted
  // chunks have normals everywhere, and the octahedral unfolding is worst near its folds
  const Patch patch = make_patch(20, 20);
  const QuantizationGrid grid = grid_for(patch);
  ChunkData chunk = make_chunk(patch, 0, 20, 1);
  for (std::size_t v = 0; v < chunk.normals.size() / 3; ++v) {
    const double theta = 3.14159265 * static_cast<double>(v % 21) / 20.0;
    const double phi = 6.2831853 * 1.0137 * static_cast<double>(v / 21) / 20.0;
    chunk.normals[3 * v + 0] = static_cast<float>(std::sin(theta) * std::cos(phi));
    chunk.normals[3 * v + 1] = static_cast<float>(std::sin(theta) * std::sin(phi));
    chunk.normals[3 * v + 2] = static_cast<float>(std::cos(theta));
  }
  for (const int speed : {0, 7, 10}) {
    const DecodedChunk d = decode_or_die(encode_or_die(chunk, grid, speed));
    const std::vector<std::size_t> match = match_points(d, chunk.positions);
    double worst = 0;
    for (std::size_t i = 0; i < match.size(); ++i) {
      worst = std::max(worst, distance(&d.normals[3 * i], &chunk.normals[3 * match[i]]));
      EXPECT_NEAR(distance(&d.normals[3 * i], std::array<float, 3>{0, 0, 0}.data()), 1.0, 1e-5);
    }
    EXPECT_LE(worst, normal_tolerance(grid)) << "speed " << speed;
  }
}

TEST(ChunkCodecRoundTrip, SharedBoundaryVerticesDecodeBitIdentically) {
  // why: the no-cracks promise. Two chunks share vertex row 9; each is encoded on its own
  // (different vertex counts, different edgebreaker traversals) but on the same grid.
  const Patch patch = make_patch(20, 20);
  const QuantizationGrid grid = grid_for(patch);
  std::vector<std::size_t> ids_a, ids_b;
  const ChunkData a = make_chunk(patch, 0, 9, 1, &ids_a);
  const ChunkData b = make_chunk(patch, 9, 20, 2, &ids_b);
  for (const int speed : {0, 7, 10}) {
    SCOPED_TRACE("speed " + std::to_string(speed));
    const DecodedChunk da = decode_or_die(encode_or_die(a, grid, speed));
    const DecodedChunk db = decode_or_die(encode_or_die(b, grid, speed));
    const std::vector<std::size_t> ma = match_points(da, a.positions),
                                   mb = match_points(db, b.positions);
    // decoded point -> patch vertex, for both chunks
    std::map<std::size_t, std::size_t> point_of_a, point_of_b;
    for (std::size_t i = 0; i < ma.size(); ++i) point_of_a[ids_a[ma[i]]] = i;
    for (std::size_t i = 0; i < mb.size(); ++i) point_of_b[ids_b[mb[i]]] = i;
    int shared = 0;
    for (int i = 0; i <= patch.nx; ++i) {
      const std::size_t g = patch.vertex(i, 9);
      ASSERT_TRUE(point_of_a.count(g) && point_of_b.count(g)) << "boundary vertex " << i;
      const std::size_t pa = point_of_a[g], pb = point_of_b[g];
      EXPECT_EQ(std::memcmp(&da.positions[3 * pa], &db.positions[3 * pb], 3 * sizeof(float)), 0)
          << "position of boundary vertex " << i;
      EXPECT_EQ(std::memcmp(&da.normals[3 * pa], &db.normals[3 * pb], 3 * sizeof(float)), 0)
          << "normal of boundary vertex " << i;
      ++shared;
    }
    EXPECT_EQ(shared, 21);
  }
}

TEST(ChunkCodecRoundTrip, ReusedEncoderIsDeterministic) {
  // why: the server's checksum comes from encoding + decoding its own chunks; the same chunk
  // must give the same bytes whichever chunks the encoder saw before
  const Patch patch = make_patch(12, 12);
  const QuantizationGrid grid = grid_for(patch);
  const ChunkData a = make_chunk(patch, 0, 6, 1), b = make_chunk(patch, 6, 12, 2);
  ChunkEncoder encoder(grid);
  std::string first, second, other, error;
  ASSERT_TRUE(encoder.encode(a, first, &error)) << error;
  ASSERT_TRUE(encoder.encode(b, other, &error)) << error;
  ASSERT_TRUE(encoder.encode(a, second, &error)) << error;
  EXPECT_EQ(first, second);
  EXPECT_EQ(first, encode_or_die(a, grid));
  EXPECT_NE(first, other);
}

TEST(ChunkCodecRoundTrip, NonManifoldVertexIsSplitButTrianglesSurvive) {
  // why: a chunk cut out of a closed mesh can hold two fans that meet at one vertex (a
  // bowtie); edgebreaker gives each fan its own point. Positions are bit-identical copies.
  QuantizationGrid grid;
  grid.origin[0] = grid.origin[1] = grid.origin[2] = -1.0f;
  grid.range = 2.0f;
  ChunkData bowtie;
  bowtie.positions = {0, 0, 0, 0.5f, 0, 0, 0, 0.5f, 0, -0.5f, 0, 0, 0, -0.5f, 0};
  for (int i = 0; i < 5; ++i) bowtie.normals.insert(bowtie.normals.end(), {0, 0, 1});
  bowtie.indices = {0, 1, 2, 0, 3, 4};
  const DecodedChunk edgebreaker = decode_or_die(encode_or_die(bowtie, grid, 7));
  const DecodedChunk sequential = decode_or_die(encode_or_die(bowtie, grid, 10));
  EXPECT_EQ(edgebreaker.indices.size(), 6u);
  EXPECT_EQ(edgebreaker.positions.size(), 3u * 6);  // the shared vertex, twice
  EXPECT_EQ(sequential.positions.size(), 3u * 5);
  // the geometry is the same either way
  EXPECT_EQ(geometry_checksum(edgebreaker), geometry_checksum(sequential));
}

TEST(ChunkCodecRoundTrip, ZeroAreaTriangleWithDistinctIndicesIsKept) {
  // why: repeated indices are refused because edgebreaker would drop the triangle; coincident
  // positions under distinct indices are legal and must not lose the face
  QuantizationGrid grid;
  ChunkData c;
  c.positions = {0.1f, 0.1f, 0.1f, 0.9f, 0.1f, 0.1f, 0.1f, 0.9f, 0.1f, 0.1f, 0.1f, 0.1f};
  for (int i = 0; i < 4; ++i) c.normals.insert(c.normals.end(), {0, 0, 1});
  c.indices = {0, 1, 2, 3, 1, 0};
  for (const int speed : {0, 7, 10}) {
    EXPECT_EQ(decode_or_die(encode_or_die(c, grid, speed)).indices.size(), 6u) << "speed " << speed;
  }
}

TEST(ChunkCodecRoundTrip, EncodedSizeOfTheTestPatch) {
  // labelled regression (Draco 1.5.5, speed 7): the 20x20-cell patch, 441 vertices and 800
  // triangles, encodes to 1,647 bytes (12.3x); raw float positions + normals + uint32
  // indices is 20,184 bytes. The property is the ratio; the byte bound catches a lost
  // quantization (per-chunk or missing quantization would be several times bigger).
  const Patch patch = make_patch(20, 20);
  const ChunkData chunk = make_chunk(patch, 0, 20, 1);
  const std::string bytes = encode_or_die(chunk, grid_for(patch), 7);
  const std::size_t raw = (chunk.positions.size() + chunk.normals.size()) * sizeof(float) +
                          chunk.indices.size() * sizeof(std::uint32_t);
  EXPECT_EQ(raw, 20184u);
  EXPECT_LT(bytes.size(), 2000u);
  EXPECT_GT(static_cast<double>(raw) / static_cast<double>(bytes.size()), 5.0);
  std::printf("[ info ] test patch: %zu raw bytes -> %zu Draco bytes (%.1fx)\n", raw, bytes.size(),
              static_cast<double>(raw) / static_cast<double>(bytes.size()));
}

// --- golden bytes ------------------------------------------------------------------------------

// A fixed 3 x 2-cell chunk whose every value is exact in binary (positions on multiples of
// 1/8, normals (0, 0, 1) and 3-4-5 tilts), on a fixed grid: what it encodes to depends on
// the codec alone.
ChunkData golden_chunk() {
  static const float kNormals[4][3] = {
      {0, 0, 1}, {0.6f, 0, 0.8f}, {0, 0.6f, 0.8f}, {-0.6f, 0, 0.8f}};
  ChunkData c;
  c.chunk_id = 7;
  c.version = 1;
  for (int j = 0; j <= 2; ++j)
    for (int i = 0; i <= 3; ++i) {
      c.positions.insert(c.positions.end(),
                         {0.25f * static_cast<float>(i), 0.25f * static_cast<float>(j),
                          0.125f * static_cast<float>((i + 2 * j) % 3)});
      const float* n = kNormals[(i + j) % 4];
      c.normals.insert(c.normals.end(), {n[0], n[1], n[2]});
    }
  const auto v = [](int i, int j) { return static_cast<std::uint32_t>(j * 4 + i); };
  for (int j = 0; j < 2; ++j)
    for (int i = 0; i < 3; ++i) {
      c.indices.insert(c.indices.end(), {v(i, j), v(i + 1, j), v(i + 1, j + 1)});
      c.indices.insert(c.indices.end(), {v(i, j), v(i + 1, j + 1), v(i, j + 1)});
    }
  return c;
}

QuantizationGrid golden_grid() {
  QuantizationGrid grid;
  grid.origin[0] = grid.origin[1] = grid.origin[2] = -1.0f;
  grid.range = 2.0f;  // position_bits 14, normal_bits 10: the session defaults
  return grid;
}

std::string to_hex(const std::string& bytes) {
  static const char kDigits[] = "0123456789abcdef";
  std::string out;
  for (const unsigned char b : bytes) {
    out.push_back(kDigits[b >> 4]);
    out.push_back(kDigits[b & 15]);
  }
  return out;
}

// golden_chunk() on golden_grid() at speed 7 (the live default), Draco 1.5.5. These are the
// bytes every client decodes (the C++ library, draco3d in the page): if an encoder change
// moves them, the wire changed; update them deliberately, after checking that the clients
// still decode the new bytes.
constexpr const char* kGoldenChunkHex =
    "445241434f020201010000000c0c000c0200047fbaf629ff011101ff000002000903000001090300"
    "010203010101000e03ad0a01101f55055515ad0a062ac827defa80feefff00d0ff00e0ff00d0fffd"
    "0f0000f85f0001000040ff45000000e0ff000000f45f00200000ff3700000003010101a5065515ff"
    "ffff67ad1aff1fad02fffffffffffffffb550d08fe6a393ca08e5780ff030000ff010000000080bf"
    "000080bf000080bf000000400e0a";

TEST(ChunkCodecGolden, TheFixedChunkEncodesToTheGoldenBytes) {
  EXPECT_EQ(to_hex(encode_or_die(golden_chunk(), golden_grid(), 7)), kGoldenChunkHex);
}

TEST(ChunkCodecGolden, TheGoldenBytesDecodeToTheFixedChunk) {
  // the decoder keeps reading what was sent before: every triangle, positions on the grid
  std::string bytes;
  for (std::size_t i = 0; i + 1 < std::strlen(kGoldenChunkHex); i += 2)
    bytes.push_back(static_cast<char>(std::stoi(std::string(kGoldenChunkHex + i, 2), nullptr, 16)));
  const ChunkData chunk = golden_chunk();
  const DecodedChunk d = decode_or_die(bytes);
  const std::vector<std::size_t> match = match_points(d, chunk.positions);
  EXPECT_EQ(triangle_set(d.indices, &match), triangle_set(chunk.indices));
  for (std::size_t i = 0; i < match.size(); ++i) {
    EXPECT_LE(distance(&d.positions[3 * i], &chunk.positions[3 * match[i]]),
              position_tolerance(golden_grid()));
    EXPECT_LE(distance(&d.normals[3 * i], &chunk.normals[3 * match[i]]),
              normal_tolerance(golden_grid()));
  }
  EXPECT_EQ(geometry_checksum(d),
            geometry_checksum(decode_or_die(encode_or_die(chunk, golden_grid(), 7))));
}

// FNV-1a over the bytes: a short stand-in for a whole encoded buffer in an assertion.
std::uint64_t fnv1a(const std::string& bytes) {
  std::uint64_t h = 14695981039346656037ull;
  for (const char c : bytes) h = (h ^ static_cast<unsigned char>(c)) * 1099511628211ull;
  return h;
}

TEST(ChunkCodec, EncodedBytesArePinned) {
  // why: the encoded bytes are the wire format, and the codec's internals may be refactored;
  // a change that alters one byte must show up here (and be deliberate). The 3x3-cell patch
  // uses only arithmetic and sqrt (no libm sin/cos), on an explicit grid. Labelled
  // regression (Draco 1.5.5): re-pin only with a wire-format change.
  const Patch patch = [] {
    Patch p;
    p.nx = p.ny = 3;
    for (int j = 0; j <= 3; ++j) {
      for (int i = 0; i <= 3; ++i) {
        const std::uint64_t v = static_cast<std::uint64_t>(p.vertex(i, j));
        p.positions.insert(p.positions.end(),
                           {-0.5f + i / 3.0f, -0.5f + j / 3.0f, 0.05f * hash_noise(v)});
        const float nx = 0.2f * hash_noise(v + 100), ny = 0.2f * hash_noise(v + 200);
        const float len = std::sqrt(nx * nx + ny * ny + 1.0f);
        p.normals.insert(p.normals.end(), {nx / len, ny / len, 1.0f / len});
      }
    }
    return p;
  }();
  QuantizationGrid grid;
  grid.origin[0] = grid.origin[1] = grid.origin[2] = -1.0f;
  grid.range = 2.0f;
  const ChunkData chunk = make_chunk(patch, 0, 3, 1);
  struct Pin {
    int speed;
    std::size_t size;
    std::uint64_t fnv;
  };
  const Pin pins[] = {{0, 234, 0x0747f58d3f6b75fbull},    // edgebreaker, slowest
                      {7, 224, 0xfcd8c62be981bb78ull},    // edgebreaker, the live default
                      {10, 260, 0xaee904edc02b1e70ull}};  // sequential
  for (const Pin& pin : pins) {
    const std::string bytes = encode_or_die(chunk, grid, pin.speed);
    EXPECT_EQ(bytes.size(), pin.size) << "speed " << pin.speed;
    EXPECT_EQ(fnv1a(bytes), pin.fnv) << "speed " << pin.speed << std::hex << ": 0x" << fnv1a(bytes);
  }
}

// --- checksums ---------------------------------------------------------------------------------

// The same chunk with vertices renumbered by `perm` (new index of old vertex v is perm[v]),
// triangles reversed in order and each triangle starting at its second corner.
ChunkData permuted(const ChunkData& c, const std::vector<std::uint32_t>& perm) {
  ChunkData p = c;
  for (std::size_t v = 0; v < perm.size(); ++v) {
    std::copy_n(&c.positions[3 * v], 3, &p.positions[3 * perm[v]]);
    std::copy_n(&c.normals[3 * v], 3, &p.normals[3 * perm[v]]);
  }
  p.indices.clear();
  for (std::size_t f = c.indices.size() / 3; f-- > 0;) {
    const std::uint32_t a = perm[c.indices[3 * f]], b = perm[c.indices[3 * f + 1]],
                        d = perm[c.indices[3 * f + 2]];
    p.indices.insert(p.indices.end(), {b, d, a});
  }
  return p;
}

std::vector<std::uint32_t> scrambled_order(std::size_t n) {
  std::vector<std::uint32_t> perm(n);
  std::iota(perm.begin(), perm.end(), 0u);
  // a fixed, seedless shuffle: sort by hash
  std::sort(perm.begin(), perm.end(), [](std::uint32_t x, std::uint32_t y) {
    return hash_noise(x + 1000) < hash_noise(y + 1000);
  });
  return perm;
}

TEST(ChunkCodecChecksum, IndependentOfVertexAndTriangleOrder) {
  const Patch patch = make_patch(10, 10);
  const QuantizationGrid grid = grid_for(patch);
  const ChunkData chunk = make_chunk(patch, 0, 10, 1);
  const ChunkData shuffled = permuted(chunk, scrambled_order(chunk.positions.size() / 3));
  ASSERT_NE(chunk.indices, shuffled.indices);
  for (const int speed : {7, 10}) {
    SCOPED_TRACE("speed " + std::to_string(speed));
    const DecodedChunk a = decode_or_die(encode_or_die(chunk, grid, speed));
    const DecodedChunk b = decode_or_die(encode_or_die(shuffled, grid, speed));
    EXPECT_EQ(geometry_checksum(a), geometry_checksum(b));
  }
  // and on decoded data directly: renumbering a decoded chunk keeps its checksum
  const DecodedChunk d = decode_or_die(encode_or_die(chunk, grid));
  ChunkData as_input{0, 0, d.positions, d.normals, d.indices};
  const ChunkData p = permuted(as_input, scrambled_order(d.positions.size() / 3));
  EXPECT_EQ(geometry_checksum(d),
            geometry_checksum(DecodedChunk{p.positions, p.normals, p.indices}));
}

TEST(ChunkCodecChecksum, ChangesWhenOneVertexMovesMoreThanAStep) {
  const Patch patch = make_patch(10, 10);
  const QuantizationGrid grid = grid_for(patch);
  const ChunkData chunk = make_chunk(patch, 0, 10, 1);
  const std::uint64_t base = geometry_checksum(decode_or_die(encode_or_die(chunk, grid)));

  ChunkData moved = chunk;
  moved.positions[3 * 60 + 0] += static_cast<float>(1.5 * position_step(grid));
  EXPECT_NE(geometry_checksum(decode_or_die(encode_or_die(moved, grid))), base);

  // a flipped triangle is a different surface too
  ChunkData flipped = chunk;
  std::swap(flipped.indices[0], flipped.indices[1]);
  EXPECT_NE(geometry_checksum(decode_or_die(encode_or_die(flipped, grid))), base);

  // while a move far below half a step quantizes to the same integers
  ChunkData nudged = chunk;
  const float x = nudged.positions[3 * 60];
  nudged.positions[3 * 60] = std::nextafter(x, INFINITY);
  const DecodedChunk n = decode_or_die(encode_or_die(nudged, grid));
  const DecodedChunk o = decode_or_die(encode_or_die(chunk, grid));
  // (unless x sat exactly on a rounding boundary, which this patch's vertex 60 does not)
  EXPECT_EQ(geometry_checksum(n), geometry_checksum(o));
}

// The server skips encoding a dirty chunk whose quantized hash did not change, so an equal
// hash must mean equal decoded triangles. Seeded nudges of up to 0.6 steps (positions) and
// about one octahedral spacing (normals): some cross a rounding boundary, most do not, and
// for every one an equal hash comes with an equal decoded checksum.
TEST(ChunkCodecQuantizedHash, EqualHashesDecodeToEqualGeometry) {
  const Patch patch = make_patch(12, 12);
  const QuantizationGrid grid = grid_for(patch);
  const ChunkData chunk = make_chunk(patch, 0, 12, 1);
  const std::uint64_t base_hash = quantized_geometry_hash(chunk, grid);
  const std::uint64_t base_sum = geometry_checksum(decode_or_die(encode_or_die(chunk, grid)));
  EXPECT_EQ(quantized_geometry_hash(chunk, grid), base_hash) << "deterministic";
  const double step = position_step(grid);
  const double spacing = 2.0 / (std::ldexp(1.0, grid.normal_bits) - 2.0);
  int equal = 0, different = 0;
  for (std::uint64_t trial = 0; trial < 60; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    ChunkData nudged = chunk;
    for (std::size_t v = 0; v < 3; ++v) {
      const std::size_t vertex = (trial * 37 + v * 11) % (nudged.positions.size() / 3);
      for (int k = 0; k < 3; ++k) {
        const std::uint64_t salt = trial * 1000 + v * 10 + static_cast<std::uint64_t>(k);
        nudged.positions[3 * vertex + k] += static_cast<float>(0.6 * step * hash_noise(salt));
        nudged.normals[3 * vertex + k] += static_cast<float>(0.5 * spacing * hash_noise(salt + 7));
      }
    }
    const bool same_hash = quantized_geometry_hash(nudged, grid) == base_hash;
    const bool same_sum = geometry_checksum(decode_or_die(encode_or_die(nudged, grid))) == base_sum;
    if (same_hash) {
      EXPECT_TRUE(same_sum) << "an equal hash must decode to the same triangles";
    }
    (same_hash ? equal : different) += 1;
  }
  // both outcomes happen, so the test sees both sides of the rounding
  EXPECT_GT(equal, 0);
  EXPECT_GT(different, 0);

  // a move of more than a step, a turned normal, a flipped triangle: a different hash
  ChunkData moved = chunk;
  moved.positions[3 * 60 + 1] += static_cast<float>(1.5 * step);
  EXPECT_NE(quantized_geometry_hash(moved, grid), base_hash);
  ChunkData turned = chunk;
  turned.normals[3 * 60 + 0] += 0.2f;
  EXPECT_NE(quantized_geometry_hash(turned, grid), base_hash);
  ChunkData flipped = chunk;
  std::swap(flipped.indices[0], flipped.indices[1]);
  EXPECT_NE(quantized_geometry_hash(flipped, grid), base_hash);
  // the same chunk on another grid codes other integers
  QuantizationGrid finer = grid;
  finer.position_bits += 1;
  EXPECT_NE(quantized_geometry_hash(chunk, finer), base_hash);
}

TEST(ChunkCodecChecksum, ReplicaChecksumCombinesChunksById) {
  const Patch patch = make_patch(10, 10);
  const QuantizationGrid grid = grid_for(patch);
  const DecodedChunk a = decode_or_die(encode_or_die(make_chunk(patch, 0, 5, 1), grid));
  const DecodedChunk b = decode_or_die(encode_or_die(make_chunk(patch, 5, 10, 2), grid));
  const std::map<std::uint32_t, DecodedChunk> replica{{1, a}, {2, b}};
  const std::map<std::uint32_t, std::uint64_t> sums{{1, geometry_checksum(a)},
                                                    {2, geometry_checksum(b)}};
  EXPECT_EQ(replica_checksum(replica), replica_checksum(sums));
  // swapping which id holds which geometry is a different replica
  EXPECT_NE(replica_checksum(replica),
            replica_checksum(std::map<std::uint32_t, DecodedChunk>{{1, b}, {2, a}}));
  // a missing chunk is a different replica
  EXPECT_NE(replica_checksum(replica),
            replica_checksum(std::map<std::uint32_t, DecodedChunk>{{1, a}}));
  EXPECT_EQ(replica_checksum(std::map<std::uint32_t, std::uint64_t>{}),
            replica_checksum(std::map<std::uint32_t, DecodedChunk>{}));
}

// --- untrusted bytes -----------------------------------------------------------------------------

// A decoded chunk that is internally consistent: what decode_chunk promises on success.
void expect_consistent(const DecodedChunk& d) {
  ASSERT_EQ(d.positions.size() % 3, 0u);
  ASSERT_EQ(d.normals.size(), d.positions.size());
  ASSERT_EQ(d.indices.size() % 3, 0u);
  ASSERT_GT(d.indices.size(), 0u);
  for (const std::uint32_t i : d.indices) ASSERT_LT(i, d.positions.size() / 3);
  for (const float v : d.positions) ASSERT_TRUE(std::isfinite(v));
  for (const float v : d.normals) ASSERT_TRUE(std::isfinite(v));
}

DecodedChunk sentinel_chunk() {
  return DecodedChunk{{1.0f, 2.0f, 3.0f}, {0.0f, 0.0f, 1.0f}, {7, 7, 7}};
}

void expect_sentinel(const DecodedChunk& d) {
  EXPECT_EQ(d.positions, (std::vector<float>{1.0f, 2.0f, 3.0f}));
  EXPECT_EQ(d.normals, (std::vector<float>{0.0f, 0.0f, 1.0f}));
  EXPECT_EQ(d.indices, (std::vector<std::uint32_t>{7, 7, 7}));
}

TEST(ChunkCodecDecode, EveryTruncatedPrefixFailsCleanly) {
  // why: a connection can drop mid-message; every prefix must be refused, never crash
  // (this runs under ASan + UBSan in CI)
  const Patch patch = make_patch(8, 8);
  const ChunkData chunk = make_chunk(patch, 0, 8, 1);
  for (const int speed : {0, 7, 10}) {
    const std::string bytes = encode_or_die(chunk, grid_for(patch), speed);
    int accepted = 0;
    for (std::size_t n = 0; n < bytes.size(); ++n) {
      DecodedChunk out = sentinel_chunk();
      std::string error;
      const std::string prefix = bytes.substr(0, n);  // its own allocation: ASan sees overreads
      if (decode_chunk(prefix, out, &error)) {
        ++accepted;
        ADD_FAILURE() << "speed " << speed << ": prefix of " << n << "/" << bytes.size()
                      << " bytes decoded";
      } else {
        EXPECT_FALSE(error.empty());
        expect_sentinel(out);
      }
    }
    EXPECT_EQ(accepted, 0) << "speed " << speed;
  }
}

TEST(ChunkCodecDecode, RandomGarbageFailsCleanly) {
  std::uint64_t counter = 0;
  const auto random_bytes = [&](std::size_t n) {
    std::string s(n, '\0');
    for (char& ch : s)
      ch = static_cast<char>(static_cast<std::uint8_t>(hash_noise(++counter) * 127.5f + 128));
    return s;
  };
  // a valid header in front, so the garbage reaches Draco's connectivity decoders
  const std::string headers[] = {"", std::string("DRACO\x02\x02\x01\x01\x00\x00", 11),
                                 std::string("DRACO\x02\x02\x01\x00\x00\x00", 11)};
  int accepted = 0;
  for (const std::string& header : headers) {
    for (int round = 0; round < 300; ++round) {
      const std::string bytes = header + random_bytes(static_cast<std::size_t>(round * 7 % 600));
      DecodedChunk out = sentinel_chunk();
      std::string error;
      if (decode_chunk(bytes, out, &error)) {
        ++accepted;
        expect_consistent(out);
      } else {
        EXPECT_FALSE(error.empty());
        expect_sentinel(out);
      }
    }
  }
  EXPECT_EQ(accepted, 0);
}

TEST(ChunkCodecDecode, MutatedBuffersFailOrDecodeConsistently) {
  // why: bit flips inside a real buffer reach much deeper into Draco than random bytes; a
  // flip may still give a valid (different) mesh, which must then be self-consistent
  const Patch patch = make_patch(8, 8);
  const ChunkData chunk = make_chunk(patch, 0, 8, 1);
  for (const int speed : {7, 10}) {
    const std::string bytes = encode_or_die(chunk, grid_for(patch), speed);
    int accepted = 0;
    for (std::uint64_t round = 0; round < 1500; ++round) {
      std::string m = bytes;
      const int flips = 1 + static_cast<int>(round % 3);
      for (int k = 0; k < flips; ++k) {
        const double u = 0.5 * (hash_noise(round * 7 + k) + 1.0);
        const std::size_t at = std::min(m.size() - 1, static_cast<std::size_t>(u * m.size()));
        m[at] = static_cast<char>(m[at] ^ (1 << ((round + k) % 8)));
      }
      DecodedChunk out = sentinel_chunk();
      std::string error;
      if (decode_chunk(m, out, &error)) {
        ++accepted;
        expect_consistent(out);
      } else {
        expect_sentinel(out);
      }
    }
    std::printf("[ info ] speed %d: %d of 1500 mutated buffers still decoded\n", speed, accepted);
  }
}

TEST(ChunkCodecDecode, HeaderCountsOverTheLimitAreRefusedBeforeDecoding) {
  // why: Draco sizes its tables from these counts; a 20-byte message must not make the
  // decoder allocate gigabytes
  const std::string seq_header("DRACO\x02\x02\x01\x00\x00\x00", 11);
  const std::string eb_header("DRACO\x02\x02\x01\x01\x00\x00", 11);
  const std::string huge("\xff\xff\xff\xff\x0f", 5);  // varint 2^32 - 1
  const std::string cases[] = {
      seq_header + "\x01" + huge,                                 // 1 face, 4G points
      seq_header + huge + "\x03",                                 // 4G faces
      eb_header + std::string("\x00", 1) + "\x03" + huge,         // 3 vertices, 4G faces
      eb_header + std::string("\x00", 1) + huge + "\x01",         // 4G vertices
      eb_header + std::string("\x00\x03\x01\x00\x01", 5) + huge,  // 4G split symbols
  };
  for (const std::string& bytes : cases) {
    DecodedChunk out = sentinel_chunk();
    std::string error;
    EXPECT_FALSE(decode_chunk(bytes + std::string(32, '\0'), out, &error));
    EXPECT_NE(error.find("limit"), std::string::npos) << error;
    expect_sentinel(out);
  }
}

TEST(ChunkCodecDecode, RefusesBuffersThatAreNotOurChunks) {
  const Patch patch = make_patch(4, 4);
  const std::string good = encode_or_die(make_chunk(patch, 0, 4, 1), grid_for(patch));
  ASSERT_GE(good.size(), 11u);
  const auto with_byte = [&](std::size_t at, char value) {
    std::string s = good;
    s[at] = value;
    return s;
  };
  const std::string cases[] = {
      "",
      "DRACO",
      with_byte(0, 'X'),      // magic
      with_byte(5, '\x01'),   // bitstream 1.2
      with_byte(6, '\x03'),   // bitstream 2.3
      with_byte(7, '\x00'),   // point cloud
      with_byte(8, '\x02'),   // unknown mesh method
      with_byte(10, '\x80'),  // metadata flag
      std::string(kMaxEncodedChunkBytes + 1, 'D'),
  };
  for (const std::string& bytes : cases) {
    DecodedChunk out = sentinel_chunk();
    std::string error;
    EXPECT_FALSE(decode_chunk(bytes, out, &error)) << "case of " << bytes.size() << " bytes";
    EXPECT_FALSE(error.empty());
    expect_sentinel(out);
  }
  // a null error pointer is allowed
  DecodedChunk out;
  EXPECT_FALSE(decode_chunk("DRACO", out, nullptr));
}

// --- encode rejects
// -------------------------------------------------------------------------------

TEST(ChunkCodecEncode, RejectsMalformedInputAndLeavesOutputUnchanged) {
  const Patch patch = make_patch(4, 4);
  const QuantizationGrid grid = grid_for(patch);
  const ChunkData good = make_chunk(patch, 0, 4, 1);
  struct Case {
    const char* why;
    ChunkData chunk;
  };
  std::vector<Case> cases;
  const auto add = [&](const char* why, auto&& mutate) {
    ChunkData c = good;
    mutate(c);
    cases.push_back({why, std::move(c)});
  };
  add("empty", [](ChunkData& c) { c = ChunkData{}; });
  add("no triangles", [](ChunkData& c) { c.indices.clear(); });
  add("positions not xyz", [](ChunkData& c) { c.positions.pop_back(); });
  add("normals size differs", [](ChunkData& c) { c.normals.resize(c.normals.size() - 3); });
  add("indices not triples", [](ChunkData& c) { c.indices.pop_back(); });
  add("index out of range",
      [](ChunkData& c) { c.indices[4] = static_cast<std::uint32_t>(c.positions.size() / 3); });
  add("repeated index a == b", [](ChunkData& c) { c.indices[1] = c.indices[0]; });
  add("repeated index a == c", [](ChunkData& c) { c.indices[5] = c.indices[3]; });
  add("NaN position", [](ChunkData& c) { c.positions[7] = NAN; });
  add("infinite normal", [](ChunkData& c) { c.normals[2] = INFINITY; });
  add("outside the grid",
      [&](ChunkData& c) { c.positions[0] = grid.origin[0] + grid.range * 1.01f; });
  add("just below the origin",
      [&](ChunkData& c) { c.positions[2] = std::nextafter(grid.origin[2], -INFINITY); });
  for (const Case& c : cases) {
    std::string out = "untouched", error;
    EXPECT_FALSE(encode_chunk(c.chunk, grid, {}, out, &error)) << c.why;
    EXPECT_FALSE(error.empty()) << c.why;
    EXPECT_EQ(out, "untouched") << c.why;
  }
  // and the good chunk passes, also with a null error pointer
  std::string out;
  EXPECT_TRUE(encode_chunk(good, grid, {}, out, nullptr));
  EXPECT_FALSE(out.empty());
}

TEST(ChunkCodecEncode, RejectsAnInvalidGridOrSpeed) {
  const Patch patch = make_patch(4, 4);
  const ChunkData chunk = make_chunk(patch, 0, 4, 1);
  QuantizationGrid bad = grid_for(patch);
  bad.range = -1.0f;
  std::string out = "untouched", error;
  EXPECT_FALSE(encode_chunk(chunk, bad, {}, out, &error));
  EXPECT_EQ(out, "untouched");
  EncodeOptions fast;
  fast.speed = 11;
  EXPECT_FALSE(encode_chunk(chunk, grid_for(patch), fast, out, &error));
  EXPECT_NE(error.find("speed"), std::string::npos) << error;
  EXPECT_EQ(out, "untouched");
}

}  // namespace
}  // namespace sculpt::codec
