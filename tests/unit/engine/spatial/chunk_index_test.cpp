// The chunk index (spatial/chunk_index.h): ids never reused, and every query of the tree
// answers what a scan of every chunk's bounds answers, through seeded random creates,
// removes, grows, shrinks and restores (the seed is printed).

#include "engine/spatial/chunk_index.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <iostream>
#include <random>
#include <string>
#include <vector>

namespace sculpt::engine {
namespace {

Aabb box(const Vec3& lo, const Vec3& hi) {
  Aabb b;
  b.expand(lo);
  b.expand(hi);
  return b;
}

std::vector<ChunkId> scan_sphere(const ChunkIndex& index, const Vec3& c, float r) {
  std::vector<ChunkId> out;
  for (std::size_t id = 0; id < index.id_count(); ++id) {
    const auto chunk = static_cast<ChunkId>(id);
    if (index.is_alive(chunk) && index.at(chunk).bounds.intersects_sphere(c, r))
      out.push_back(chunk);
  }
  return out;
}

std::vector<ChunkId> scan_box(const ChunkIndex& index, const Aabb& b) {
  std::vector<ChunkId> out;
  for (std::size_t id = 0; id < index.id_count(); ++id) {
    const auto chunk = static_cast<ChunkId>(id);
    if (!index.is_alive(chunk)) continue;
    const Aabb& a = index.at(chunk).bounds;
    bool overlap = !a.empty();
    for (int i = 0; i < 3; ++i) overlap = overlap && a.min[i] <= b.max[i] && a.max[i] >= b.min[i];
    if (overlap) out.push_back(chunk);
  }
  return out;
}

std::vector<ChunkId> sphere_query(const ChunkIndex& index, const Vec3& c, float r) {
  std::vector<ChunkId> out;
  index.for_each_in_sphere(c, r, [&](ChunkId id) { out.push_back(id); });
  std::sort(out.begin(), out.end());
  return out;
}

TEST(ChunkIndex, IdsAreNeverReused) {
  ChunkIndex index;
  const ChunkId a = index.create({}, 0, box(Vec3(0, 0, 0), Vec3(1, 1, 1)));
  const ChunkId b = index.create({}, 0, box(Vec3(2, 0, 0), Vec3(3, 1, 1)));
  EXPECT_EQ(a, 0);
  EXPECT_EQ(b, 1);
  index.remove(a);
  EXPECT_FALSE(index.is_alive(a));
  EXPECT_EQ(index.alive_count(), 1u);
  const ChunkId c = index.create({}, 0, box(Vec3(0, 0, 0), Vec3(1, 1, 1)));
  EXPECT_EQ(c, 2);
  EXPECT_EQ(index.id_count(), 3u);
  EXPECT_FALSE(index.is_alive(kNoChunk));
  EXPECT_FALSE(index.is_alive(3));
}

TEST(ChunkIndex, RemovedChunksAreNotFoundAndRestoredOnesAre) {
  ChunkIndex index;
  const ChunkId a =
      index.create({FaceHandle(4), FaceHandle(7)}, 2, box(Vec3(0, 0, 0), Vec3(1, 1, 1)));
  const ChunkId b = index.create({}, 0, box(Vec3(5, 0, 0), Vec3(6, 1, 1)));
  index.remove(a);
  EXPECT_TRUE(index.at(a).faces.empty());
  EXPECT_EQ(sphere_query(index, Vec3(0.5f, 0.5f, 0.5f), 0.1f), std::vector<ChunkId>{});
  EXPECT_EQ(index.bounds().min[0], 5.0f);  // the root covers the alive chunks only
  // undo brings it back under the same id, content and all
  index.restore(a, true, {FaceHandle(4), FaceHandle(7)}, 2, box(Vec3(0, 0, 0), Vec3(1, 1, 1)));
  EXPECT_TRUE(index.is_alive(a));
  EXPECT_EQ(index.at(a).live_faces, 2u);
  EXPECT_EQ(sphere_query(index, Vec3(0.5f, 0.5f, 0.5f), 0.1f), std::vector<ChunkId>{a});
  EXPECT_EQ(index.bounds().min[0], 0.0f);
  // restoring "not alive" removes it again
  index.restore(b, false, {}, 0, Aabb{});
  EXPECT_FALSE(index.is_alive(b));
  EXPECT_EQ(index.alive_count(), 1u);
  index.remove(a);
  EXPECT_TRUE(index.bounds().empty());
}

TEST(ChunkIndex, GrowAndSetBoundsMoveWhereAChunkIsFound) {
  ChunkIndex index;
  const ChunkId a = index.create({}, 0, box(Vec3(0, 0, 0), Vec3(1, 1, 1)));
  index.create({}, 0, box(Vec3(10, 0, 0), Vec3(11, 1, 1)));
  EXPECT_TRUE(sphere_query(index, Vec3(4, 0.5f, 0.5f), 0.5f).empty());
  index.grow(a, box(Vec3(3, 0, 0), Vec3(4, 1, 1)));
  EXPECT_EQ(index.at(a).bounds.max[0], 4.0f);
  EXPECT_EQ(sphere_query(index, Vec3(4, 0.5f, 0.5f), 0.5f), std::vector<ChunkId>{a});
  index.set_bounds(a, box(Vec3(0, 0, 0), Vec3(0.5f, 0.5f, 0.5f)));  // after a recount
  EXPECT_TRUE(sphere_query(index, Vec3(4, 0.5f, 0.5f), 0.5f).empty());
  EXPECT_EQ(sphere_query(index, Vec3(0, 0, 0), 0.1f), std::vector<ChunkId>{a});
}

TEST(ChunkIndex, RayQueryVisitsFrontToBackAndStopsBehindTheClosestHit) {
  // five unit boxes in a row along +x, the ray down the row
  ChunkIndex index;
  for (int i = 0; i < 5; ++i) {
    const float x = 2.0f * static_cast<float>(i);
    index.create({}, 0, box(Vec3(x, 0, 0), Vec3(x + 1, 1, 1)));
  }
  const Vec3 origin(-1, 0.5f, 0.5f), dir(1, 0, 0);
  std::vector<ChunkId> seen;
  std::vector<float> entries;
  index.for_each_on_ray(origin, dir, 100.0f, [&](ChunkId id, float t) {
    seen.push_back(id);
    entries.push_back(t);
    return 100.0f;  // no hit: keep going
  });
  EXPECT_EQ(seen, (std::vector<ChunkId>{0, 1, 2, 3, 4}));
  EXPECT_TRUE(std::is_sorted(entries.begin(), entries.end()));
  EXPECT_FLOAT_EQ(entries[2], 5.0f);
  // a hit inside box 1 at t = 3.5: box 2 enters at 5, so nothing after box 1 is read
  seen.clear();
  index.for_each_on_ray(origin, dir, 100.0f, [&](ChunkId id, float) {
    seen.push_back(id);
    return id == 1 ? 3.5f : 100.0f;
  });
  EXPECT_EQ(seen, (std::vector<ChunkId>{0, 1}));
  // t_max bounds the ray from the start
  seen.clear();
  index.for_each_on_ray(origin, dir, 2.5f, [&](ChunkId id, float) {
    seen.push_back(id);
    return 2.5f;
  });
  EXPECT_EQ(seen, std::vector<ChunkId>{0});
}

TEST(ChunkIndex, QueriesMatchAScanThroughRandomEdits) {
  std::uint64_t seed = std::random_device{}();
  std::cout << "[ chunks   ] seed " << seed << "\n";
  SCOPED_TRACE("seed " + std::to_string(seed));
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> pos(0.0f, 10.0f), size(0.0f, 1.5f), unit(0.0f, 1.0f);
  auto random_box = [&] {
    const Vec3 lo(pos(rng), pos(rng), pos(rng));
    return box(lo, lo + Vec3(size(rng), size(rng), size(rng)));
  };

  ChunkIndex index;
  std::vector<Aabb> expected;  // by id: the bounds each chunk must have
  for (int step = 0; step < 3000; ++step) {
    const float op = unit(rng);
    const auto pick = [&] { return static_cast<ChunkId>(rng() % index.id_count()); };
    if (index.id_count() == 0 || op < 0.35f) {
      const Aabb b = random_box();
      EXPECT_EQ(index.create({}, 0, b), static_cast<ChunkId>(expected.size()));
      expected.push_back(b);
    } else if (op < 0.5f) {
      index.remove(pick());
    } else if (op < 0.7f) {
      const ChunkId id = pick();
      if (!index.is_alive(id)) continue;
      const Aabb b = random_box();
      index.grow(id, b);
      expected[static_cast<std::size_t>(id)].expand(b);
    } else if (op < 0.85f) {
      const ChunkId id = pick();
      if (!index.is_alive(id)) continue;
      const Aabb b = random_box();
      index.set_bounds(id, b);
      expected[static_cast<std::size_t>(id)] = b;
    } else {
      const ChunkId id = pick();
      const Aabb b = random_box();
      index.restore(id, true, {}, 0, b);
      expected[static_cast<std::size_t>(id)] = b;
    }
    if (step % 50 != 0) continue;

    Aabb all;
    for (std::size_t id = 0; id < expected.size(); ++id) {
      const auto chunk = static_cast<ChunkId>(id);
      if (!index.is_alive(chunk)) continue;
      ASSERT_TRUE(index.at(chunk).bounds.contains(expected[id])) << "chunk " << id;
      all.expand(index.at(chunk).bounds);
    }
    ASSERT_TRUE(index.bounds().contains(all));
    ASSERT_TRUE(all.contains(index.bounds()));
    for (int q = 0; q < 20; ++q) {
      const Vec3 c(pos(rng), pos(rng), pos(rng));
      const float r = 2.0f * unit(rng);
      ASSERT_EQ(sphere_query(index, c, r), scan_sphere(index, c, r)) << "step " << step;
      const Aabb b = random_box();
      std::vector<ChunkId> touching;
      index.chunks_touching(b, touching);
      ASSERT_EQ(touching, scan_box(index, b)) << "step " << step;
      // a ray from outside the cube of boxes, visiting everything it enters
      const Vec3 origin(-1.0f, pos(rng), pos(rng));
      const Vec3 dir(1.0f, unit(rng) - 0.5f, unit(rng) - 0.5f);
      const Vec3 inv(1.0f / dir[0], 1.0f / dir[1], 1.0f / dir[2]);
      std::vector<ChunkId> on_ray, scanned;
      float last_t = 0.0f;
      index.for_each_on_ray(origin, dir, 50.0f, [&](ChunkId id, float t) {
        EXPECT_GE(t, last_t) << "front to back";
        last_t = t;
        on_ray.push_back(id);
        return 50.0f;
      });
      for (std::size_t id = 0; id < index.id_count(); ++id) {
        const auto chunk = static_cast<ChunkId>(id);
        if (index.is_alive(chunk) && index.at(chunk).bounds.ray_entry(origin, inv, 50.0f) >= 0.0f)
          scanned.push_back(chunk);
      }
      std::sort(on_ray.begin(), on_ray.end());
      ASSERT_EQ(on_ray, scanned) << "step " << step;
    }
  }
  EXPECT_GT(index.alive_count(), 0u);
}

}  // namespace
}  // namespace sculpt::engine
