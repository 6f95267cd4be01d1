#pragma once
// What the operators' scratch buffers share. Each operator declares its own scratch type in
// its header (SculptScratch, SubdivideScratch, FlipScratch, RelaxScratch); the pipeline owns
// one of each (so one per session) and passes it in, so buffers grow to the largest dab of
// that session and are freed with it, and no thread keeps arrays for meshes it once touched.
// A scratch carries nothing from one call to the next that a result depends on: a fresh
// one and one used on another mesh give bit-identical results. Not thread-safe: one caller
// at a time.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace sculpt::engine {

// One flag per mesh element (by handle index) that a pass sets and the next pass forgets
// without clearing: each slot holds the number of the pass that set it. Grows on demand;
// begin_pass costs nothing but on the one pass in 2^32 where the numbers wrap (it clears).
// Call begin_pass before the first set.
class PassStamps {
 public:
  // Starts a pass: every slot reads unset. Sizes the slots for `elements` (more may be set).
  void begin_pass(std::size_t elements) {
    if (stamp_.size() < elements) stamp_.resize(elements * 2, 0);
    if (++pass_ == 0) {
      std::fill(stamp_.begin(), stamp_.end(), 0);
      pass_ = 1;
    }
  }
  bool is_set(std::size_t i) const { return i < stamp_.size() && stamp_[i] == pass_; }
  void set(std::size_t i) {
    if (i >= stamp_.size()) stamp_.resize((i + 1) * 2, 0);
    stamp_[i] = pass_;
  }
  void unset(std::size_t i) {
    if (i < stamp_.size()) stamp_[i] = 0;
  }

 private:
  std::vector<std::uint32_t> stamp_;
  std::uint32_t pass_ = 0;  // 0 is never a pass, so a zeroed slot is unset
};

}  // namespace sculpt::engine
