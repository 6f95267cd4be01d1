#include "session/memory_budget.h"

#include <cmath>

namespace sculpt::session {

std::uint64_t MemoryBudget::session_bytes(std::size_t faces, std::size_t chunk_bytes,
                                          std::size_t history_bytes) {
  return static_cast<std::uint64_t>(faces) * kBytesPerFace + chunk_bytes + history_bytes;
}

std::uint64_t MemoryBudget::dab_growth_bytes(double cells) {
  const double bytes = cells * kFacesPerCell * static_cast<double>(kBytesPerFace);
  return std::isfinite(bytes) && bytes < 1e18 ? static_cast<std::uint64_t>(bytes) : UINT64_MAX;
}

bool MemoryBudget::fits(std::uint64_t extra) const {
  if (max_bytes_ == 0) return true;
  const std::uint64_t used = used_bytes();
  return used <= max_bytes_ && extra <= max_bytes_ - used;
}

void MemoryBudget::update(std::uint64_t before, std::uint64_t after) {
  if (after >= before)
    used_.fetch_add(after - before, std::memory_order_relaxed);
  else
    used_.fetch_sub(before - after, std::memory_order_relaxed);
}

}  // namespace sculpt::session
