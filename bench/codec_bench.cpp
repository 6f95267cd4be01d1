// Codec benchmarks: one 2,000-triangle chunk through encode_chunk / decode_chunk
// (server/codec/chunk_codec.h), at Draco speed 7 (edgebreaker, the live-delta default) and
// 10 (sequential).
//
// The chunk is a height-field patch, 25 x 40 cells = 2,000 triangles and 1,066 vertices,
// z = 0.05 sin(3x) cos(2y) plus deterministic noise of +-0.002 (the patch Draco was first
// measured on was an icosphere patch with the same noise; sizes come out close). Grid: 14-bit
// positions on a cube twice the patch's extent, 10-bit normals. Counters:
//   bytes     encoded size
//   raw       float32 positions + float32 normals + uint32 indices
//   ratio     raw / bytes
//   tris      triangles in the chunk
// The Time column (us) is one encode, one decode, or one decode + geometry_checksum.
// Run with --benchmark_min_time=0.5 (Benchmark 1.7.1 takes a plain number of seconds).

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "codec/chunk_codec.h"
#include "codec/quantization.h"

namespace {

using namespace sculpt::codec;

float hash_noise(std::uint64_t i) {
  std::uint64_t z = i + 0x9e3779b97f4a7c15ull;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  z ^= z >> 31;
  return static_cast<float>(static_cast<double>(z >> 11) / static_cast<double>(1ull << 53) * 2.0 -
                            1.0);
}

struct Fixture {
  ChunkData chunk;
  QuantizationGrid grid;
};

// An nx x ny cell patch: 2 nx ny triangles.
Fixture make_patch(int nx, int ny) {
  Fixture out;
  float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  for (int j = 0; j <= ny; ++j) {
    for (int i = 0; i <= nx; ++i) {
      const float x = -0.5f + static_cast<float>(i) / nx,
                  y = -0.8f + 1.6f * static_cast<float>(j) / ny;
      const float z = 0.05f * std::sin(3 * x) * std::cos(2 * y) +
                      0.002f * hash_noise(static_cast<std::uint64_t>(j * (nx + 1) + i));
      const float p[3] = {x, y, z};
      for (int k = 0; k < 3; ++k) {
        out.chunk.positions.push_back(p[k]);
        lo[k] = std::min(lo[k], p[k]);
        hi[k] = std::max(hi[k], p[k]);
      }
      const float dx = 0.15f * std::cos(3 * x) * std::cos(2 * y);
      const float dy = -0.1f * std::sin(3 * x) * std::sin(2 * y);
      const float len = std::sqrt(dx * dx + dy * dy + 1);
      out.chunk.normals.insert(out.chunk.normals.end(), {-dx / len, -dy / len, 1 / len});
    }
  }
  const auto v = [nx](int i, int j) { return static_cast<std::uint32_t>(j * (nx + 1) + i); };
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      out.chunk.indices.insert(out.chunk.indices.end(), {v(i, j), v(i + 1, j), v(i + 1, j + 1)});
      out.chunk.indices.insert(out.chunk.indices.end(), {v(i, j), v(i + 1, j + 1), v(i, j + 1)});
    }
  }
  out.grid = grid_for_bounds(lo, hi);
  return out;
}

const Fixture& fixture() {
  static const Fixture f = make_patch(25, 40);
  return f;
}

double raw_bytes(const ChunkData& c) {
  return static_cast<double>((c.positions.size() + c.normals.size()) * sizeof(float) +
                             c.indices.size() * sizeof(std::uint32_t));
}

void set_counters(benchmark::State& state, std::size_t bytes) {
  const double raw = raw_bytes(fixture().chunk);
  state.counters["bytes"] = static_cast<double>(bytes);
  state.counters["raw"] = raw;
  state.counters["ratio"] = raw / static_cast<double>(bytes);
  state.counters["tris"] = static_cast<double>(fixture().chunk.indices.size() / 3);
}

// Encodes `f` at `speed` every iteration, the session's way (one configured encoder);
// returns the encoded size (0 after an error, reported to the benchmark).
std::size_t encode_loop(benchmark::State& state, const Fixture& f, int speed) {
  ChunkEncoder encoder(f.grid, EncodeOptions{speed});
  std::string bytes, error;
  for (auto _ : state) {
    if (!encoder.encode(f.chunk, bytes, &error)) {
      state.SkipWithError(error.c_str());
      return 0;
    }
    benchmark::DoNotOptimize(bytes.data());
  }
  return bytes.size();
}

void BM_Encode(benchmark::State& state) {
  set_counters(state, encode_loop(state, fixture(), static_cast<int>(state.range(0))));
}

// Encode time against chunk size, speed 7: patches of 2 range(0) range(0) triangles
// (range(0) = 8, 11, 16, 22, 32: 128 to 2,048 triangles). Time per triangle shows the fixed
// cost of one encode.
void BM_EncodeBySize(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const Fixture f = make_patch(n, n);
  const std::size_t bytes = encode_loop(state, f, 7);
  const double tris = static_cast<double>(f.chunk.indices.size() / 3);
  state.counters["tris"] = tris;
  state.counters["bytes"] = static_cast<double>(bytes);
  state.counters["us_per_tri"] =
      benchmark::Counter(tris * static_cast<double>(state.iterations()) / 1e6,
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

// Decodes the fixture's bytes at speed range(0), then `after(decoded)`, each iteration.
template <class After>
void decode_loop(benchmark::State& state, After&& after) {
  const Fixture& f = fixture();
  EncodeOptions options;
  options.speed = static_cast<int>(state.range(0));
  std::string bytes, error;
  if (!encode_chunk(f.chunk, f.grid, options, bytes, &error)) {
    state.SkipWithError(error.c_str());
    return;
  }
  DecodedChunk out;
  for (auto _ : state) {
    if (!decode_chunk(bytes, out, &error)) {
      state.SkipWithError(error.c_str());
      break;
    }
    after(out);
  }
  set_counters(state, bytes.size());
}

void BM_Decode(benchmark::State& state) {
  decode_loop(state,
              [](const DecodedChunk& out) { benchmark::DoNotOptimize(out.positions.data()); });
}

// The server's checksum path per dirty chunk: decode its own bytes, then hash.
void BM_DecodeAndChecksum(benchmark::State& state) {
  decode_loop(state,
              [](const DecodedChunk& out) { benchmark::DoNotOptimize(geometry_checksum(out)); });
}

BENCHMARK(BM_Encode)->Arg(7)->Arg(10)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_EncodeBySize)
    ->Arg(8)
    ->Arg(11)
    ->Arg(16)
    ->Arg(22)
    ->Arg(32)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Decode)->Arg(7)->Arg(10)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DecodeAndChecksum)->Arg(7)->Arg(10)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
