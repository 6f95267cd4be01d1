// Delta benchmarks: what one tick of a live session costs and sends (docs/benchmarks.md).
//
// A tick drains the dirty chunks and encodes each on the session grid
// (session/session_flush.cpp: Session::prepare_changes, then ChunkCache::encode). Here the
// standard stroke (Draw, radius 0.1, constant detail 0.01, 128 dabs on icosphere:3) is
// applied one dab per tick, as one client at 60 dabs/s against a 60 Hz tick gives; only the
// tick's work is timed:
//   BM_TickEncode        drain_dirty + chunk_geometry + ChunkEncoder::encode of every
//                        dirty chunk, per dab of the stroke. Counters:
//     chunks_per_tick    dirty chunks per dab
//     delta_bytes        Draco bytes per tick (what every recipient receives)
//     raw_bytes          float32 positions + normals and uint32 indices of the same chunks
//     ratio              raw_bytes / delta_bytes
//     us_per_chunk       encode time per chunk (geometry extraction included)
//
// Scenario mode (one run, medians over the stroke's ticks, one line of figures):
//   sculpt_delta_bench --scenario=standard [--speed=7] [--max-chunk-faces=2048]

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

#include "codec/chunk_codec.h"
#include "engine/mesh/primitives.h"
#include "engine/sculptor.h"

namespace {

using namespace sculpt;
using Clock = std::chrono::steady_clock;

engine::BrushSettings standard_brush() {
  engine::BrushSettings b;
  b.tool = engine::BrushTool::kDraw;
  b.radius_world = 0.1f;
  b.strength = 0.5f;
  b.detail_mode = engine::DetailMode::kConstant;
  b.detail_size = 0.01f;
  return b;
}

engine::Dab standard_dab(int i) {
  const double a = (i - 63.5) * 0.02;
  engine::Dab d;
  d.kind = engine::Dab::Kind::kSurfacePoint;
  d.position = engine::Vec3(static_cast<float>(std::sin(a)), 0.0f, static_cast<float>(std::cos(a)));
  d.direction = d.position;
  return d;
}

codec::QuantizationGrid session_grid(const engine::AdaptiveMesh& mesh) {
  const engine::Aabb box = mesh.chunks().bounds();
  const float lo[3] = {box.min[0], box.min[1], box.min[2]};
  const float hi[3] = {box.max[0], box.max[1], box.max[2]};
  return codec::grid_for_bounds(lo, hi);
}

struct Tick {
  std::size_t chunks = 0;
  std::size_t delta_bytes = 0;
  std::size_t raw_bytes = 0;
  double seconds = 0;
};

// Drains and encodes the dirty chunks, as a session's flush does.
Tick encode_tick(engine::AdaptiveMesh& mesh, codec::ChunkEncoder& encoder) {
  Tick t;
  const auto t0 = Clock::now();
  const engine::ChunkChanges changes = mesh.drain_dirty();
  engine::ChunkGeometry g;
  codec::ChunkData data;
  std::string bytes, error;
  for (const engine::ChunkId id : changes.updated) {
    mesh.chunk_geometry(id, g);
    if (g.indices.empty()) continue;
    t.raw_bytes += (g.positions.size() + g.normals.size()) * sizeof(float) +
                   g.indices.size() * sizeof(std::uint32_t);
    data.chunk_id = static_cast<std::uint32_t>(id);
    data.positions = std::move(g.positions);
    data.normals = std::move(g.normals);
    data.indices = std::move(g.indices);
    if (!encoder.encode(data, bytes, &error)) {
      std::fprintf(stderr, "encode failed: %s\n", error.c_str());
      std::abort();
    }
    t.delta_bytes += bytes.size();
    ++t.chunks;
  }
  t.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return t;
}

void BM_TickEncode(benchmark::State& state) {
  const int speed = static_cast<int>(state.range(0));
  Tick sum;
  std::size_t ticks = 0;
  for (auto _ : state) {
    state.PauseTiming();
    engine::Sculptor s{engine::AdaptiveMesh(engine::make_icosphere(3))};
    codec::ChunkEncoder encoder(session_grid(s.mesh()), codec::EncodeOptions{speed});
    s.mesh().drain_dirty();
    (void)s.begin_stroke(standard_brush());
    double seconds = 0;
    for (int i = 0; i < 128; ++i) {
      (void)s.dab(standard_dab(i));
      const Tick t = encode_tick(s.mesh(), encoder);
      seconds += t.seconds;
      sum.chunks += t.chunks;
      sum.delta_bytes += t.delta_bytes;
      sum.raw_bytes += t.raw_bytes;
      ++ticks;
    }
    (void)s.end_stroke();
    state.SetIterationTime(seconds);
    state.ResumeTiming();
  }
  const double n = static_cast<double>(std::max<std::size_t>(ticks, 1));
  state.counters["chunks_per_tick"] = static_cast<double>(sum.chunks) / n;
  state.counters["delta_bytes"] = static_cast<double>(sum.delta_bytes) / n;
  state.counters["raw_bytes"] = static_cast<double>(sum.raw_bytes) / n;
  state.counters["ratio"] = static_cast<double>(sum.raw_bytes) /
                            static_cast<double>(std::max<std::size_t>(sum.delta_bytes, 1));
}
BENCHMARK(BM_TickEncode)->Arg(7)->Arg(10)->UseManualTime()->Unit(benchmark::kMillisecond);

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

int run_scenario(int speed, const engine::ChunkOptions& chunks) {
  engine::Sculptor s{engine::AdaptiveMesh(engine::make_icosphere(3), chunks)};
  codec::ChunkEncoder encoder(session_grid(s.mesh()), codec::EncodeOptions{speed});
  s.mesh().drain_dirty();
  (void)s.begin_stroke(standard_brush());
  std::vector<double> chunk_counts, delta, raw, ratio, us_per_chunk, tick_ms;
  for (int i = 0; i < 128; ++i) {
    (void)s.dab(standard_dab(i));
    const Tick t = encode_tick(s.mesh(), encoder);
    if (t.chunks == 0) continue;
    chunk_counts.push_back(static_cast<double>(t.chunks));
    tick_ms.push_back(t.seconds * 1e3);
    delta.push_back(static_cast<double>(t.delta_bytes));
    raw.push_back(static_cast<double>(t.raw_bytes));
    ratio.push_back(static_cast<double>(t.raw_bytes) / static_cast<double>(t.delta_bytes));
    us_per_chunk.push_back(t.seconds * 1e6 / static_cast<double>(t.chunks));
  }
  (void)s.end_stroke();
  std::printf(
      "standard stroke, one dab per tick, speed %d, chunks of %zu..%zu faces: %zu ticks; median "
      "per tick: %.0f chunks, delta %.0f B, raw %.0f B, ratio %.1fx, encode %.0f us/chunk "
      "(%.2f ms/tick); faces after %zu\n",
      speed, chunks.min_faces_per_chunk, chunks.max_faces_per_chunk, delta.size(),
      median(chunk_counts), median(delta), median(raw), median(ratio), median(us_per_chunk),
      median(tick_ms), s.mesh().n_live_faces());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  int speed = 7;
  bool scenario = false;
  engine::ChunkOptions chunks;
  for (int i = 1; i < argc; ++i) {
    const std::string_view a = argv[i];
    if (a == "--scenario=standard")
      scenario = true;
    else if (a.starts_with("--speed="))
      speed = std::atoi(argv[i] + 8);
    else if (a.starts_with("--max-chunk-faces=")) {
      chunks.max_faces_per_chunk = static_cast<std::size_t>(std::atol(argv[i] + 18));
      chunks.min_faces_per_chunk = chunks.max_faces_per_chunk / 8;
    }
  }
  if (scenario) return run_scenario(speed, chunks);
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
