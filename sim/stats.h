// A distribution of cycle counts (probes.h: per control step, per USB task call, per
// encoder interrupt) in memory bounded by the values' range, not by the run's length: a
// histogram of the values (an exact median) and the first kKept of them in order (the
// summary lists those). Keeping every value grew the simulator by ~4 bytes an encoder
// edge: ~40,000 edges a second at top speed, over 1 GB an hour of simulated driving.
#pragma once
#include <stddef.h>
#include <stdint.h>

#include <map>
#include <vector>

namespace sim {

struct Stats {
  static constexpr size_t kKept = 20000;

  void add(uint32_t x) {
    ++hist_[x];
    if (first_.size() < kKept) first_.push_back(x);
    ++count_;
  }
  void merge(const Stats& o) {
    for (const auto& kv : o.hist_) hist_[kv.first] += kv.second;
    for (size_t i = 0; i < o.first_.size() && first_.size() < kKept; ++i)
      first_.push_back(o.first_[i]);
    count_ += o.count_;
  }
  uint64_t count() const { return count_; }
  bool empty() const { return count_ == 0; }
  // The value of rank count / 2 (0-based) in sorted order; 0 when empty.
  uint32_t median() const {
    uint64_t below = 0;
    for (const auto& kv : hist_) {
      below += kv.second;
      if (below > count_ / 2) return kv.first;
    }
    return 0;
  }
  uint32_t max() const { return hist_.empty() ? 0 : hist_.rbegin()->first; }
  uint32_t min() const { return hist_.empty() ? 0 : hist_.begin()->first; }
  const std::vector<uint32_t>& first_values() const { return first_; }  // at most kKept

 private:
  std::map<uint32_t, uint64_t> hist_;
  std::vector<uint32_t> first_;
  uint64_t count_ = 0;
};

}  // namespace sim
