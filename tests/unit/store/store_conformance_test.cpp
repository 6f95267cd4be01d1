// The SessionStore contract (store/session_store.h), run against every implementation that
// instantiates it (store_conformance.h): sessions, the log byte-exact, gaps and duplicates
// refused, reopen, snapshot pruning, limits, concurrent and async appends, and a SIGKILL in
// the middle of an append stream that must lose nothing the child reported as appended;
// leases (one holder, an epoch per holding, expiry, renew, release, two store objects
// racing) and fenced writes that store nothing under a stale epoch.

#include "unit/store/store_conformance.h"

#include <poll.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <cstdlib>
#include <functional>
#include <future>
#include <iostream>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

namespace sculpt::store {

Status append_one(SessionStore& store, const std::string& id, std::int64_t seq,
                  std::string payload) {
  const std::vector<std::string> one{std::move(payload)};
  return store.append_events(id, seq, one);
}

Status read_all(SessionStore& store, const std::string& id, std::int64_t after_seq,
                std::vector<Event>* out) {
  out->clear();
  const Status st = store.read_events(id, after_seq, [&](std::int64_t seq, std::string_view p) {
    out->push_back({seq, std::string(p)});
    return true;
  });
  if (!st) out->clear();
  return st;
}

std::int64_t last_seq_of(SessionStore& store, const std::string& id) {
  StoredSession loaded;
  const Status st = store.load_session(id, &loaded);
  EXPECT_TRUE(st.is_ok()) << st.message();
  return st ? loaded.info.last_seq : -1;
}

std::string payload_for(std::int64_t seq) {
  const std::size_t n = static_cast<std::size_t>((seq * 37) % 300);
  std::string p(n, '\0');
  for (std::size_t i = 0; i < n; ++i) {
    p[i] = static_cast<char>((static_cast<std::uint64_t>(seq) * 131u + i * 7u) & 0xffu);
  }
  return p;
}

std::string all_byte_values() {
  std::string s;
  for (int i = 0; i < 256; ++i) s.push_back(static_cast<char>(i));
  s += std::string(5, '\0');
  return s;
}

namespace {

// note: appended, not `"t" + std::to_string(t)`: GCC 12 reports a bogus -Wrestrict on that
std::string thread_session_id(int t) {
  std::string id = "t";
  id += std::to_string(t);
  return id;
}

// The child's plan: step k appends one event when k is even, a batch of three when odd, so
// the seqs that end a step are known and a batch is visible all-or-nothing.
std::vector<std::int64_t> step_ends(std::int64_t n_events) {
  std::vector<std::int64_t> ends;
  std::int64_t seq = 0;
  for (int k = 0; seq < n_events; ++k) {
    seq = std::min<std::int64_t>(n_events, seq + (k % 2 == 0 ? 1 : 3));
    ends.push_back(seq);
  }
  return ends;
}

// Runs in the forked child: never returns, never touches gtest. Reports every seq whose
// append returned ok, as 8 bytes on the pipe; -seq on a failure.
[[noreturn]] void crash_child(const StoreFactory& factory, const std::string& location,
                              std::int64_t n_events, int fd) {
  std::string error;
  auto store = factory.open(location, &error);
  if (!store) _exit(3);
  std::int64_t next = 1;
  for (const std::int64_t end : step_ends(n_events)) {
    std::vector<std::string> batch;
    for (std::int64_t s = next; s <= end; ++s) batch.push_back(payload_for(s));
    const Status st = store->append_events("crash", next, batch);
    for (std::int64_t s = next; s <= end; ++s) {
      const std::int64_t msg = st.is_ok() ? s : -s;
      if (::write(fd, &msg, sizeof msg) != static_cast<ssize_t>(sizeof msg)) _exit(4);
    }
    if (!st.is_ok()) _exit(2);
    next = end + 1;
  }
  _exit(0);
}

TEST_P(StoreConformance, CreateListLoad) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  const std::string mesh_bytes = all_byte_values();
  ASSERT_TRUE(store->create_session("s1", "first", "primitive", "icosphere:3").is_ok());
  ASSERT_TRUE(store->create_session("s-2_B", "second \xE2\x9C\x93", "mesh", mesh_bytes).is_ok());
  ASSERT_TRUE(store->create_session("s3", "", "mesh", "").is_ok());  // an empty base stays a blob

  const Status dup = store->create_session("s1", "again", "primitive", "x");
  EXPECT_EQ(dup.code(), StoreCode::kAlreadyExists) << dup.message();
  EXPECT_NE(dup.message().find("s1"), std::string::npos);

  std::vector<SessionInfo> list;
  ASSERT_TRUE(store->list_sessions(&list).is_ok());
  ASSERT_EQ(list.size(), 3u);
  std::vector<std::string> ids;
  for (const auto& s : list) {
    ids.push_back(s.id);
    EXPECT_EQ(s.last_seq, 0);
    EXPECT_FALSE(s.closed);
    EXPECT_GT(s.created_at_ms, 1'600'000'000'000);  // after 2020: real epoch milliseconds
  }
  std::sort(ids.begin(), ids.end());
  EXPECT_EQ(ids, (std::vector<std::string>{"s-2_B", "s1", "s3"}));

  StoredSession loaded;
  ASSERT_TRUE(store->load_session("s-2_B", &loaded).is_ok());
  EXPECT_EQ(loaded.info.id, "s-2_B");
  EXPECT_EQ(loaded.info.name, "second \xE2\x9C\x93");
  EXPECT_EQ(loaded.base_kind, "mesh");
  EXPECT_EQ(loaded.base, mesh_bytes);  // byte-exact, NULs included
  ASSERT_TRUE(store->load_session("s3", &loaded).is_ok());
  EXPECT_EQ(loaded.base, "");

  EXPECT_EQ(store->load_session("nope", &loaded).code(), StoreCode::kNotFound);
}

// Key hashes are bytes in, bytes out (any byte value, NUL included), kept across a reopen;
// a session created without keys reads back without keys; an oversized hash is refused and
// stores nothing.
TEST_P(StoreConformance, KeyHashesRoundTripByteExact) {
  KeyHashes keys;
  keys.editor = std::string("\0editor\xff", 8) + std::string(24, '\x01');
  keys.viewer = std::string(kMaxKeyHashBytes, '\x80');
  {
    auto store = open_store();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->create_session("keyed", "n", "primitive", "cube", keys).is_ok());
    ASSERT_TRUE(store->create_session("open", "n", "primitive", "cube").is_ok());
    KeyHashes too_long = keys;
    too_long.viewer += 'x';
    EXPECT_EQ(store->create_session("long", "n", "primitive", "cube", too_long).code(),
              StoreCode::kInvalidArgument);
  }
  auto store = open_store();  // durable, like every other field
  ASSERT_NE(store, nullptr);
  StoredSession loaded;
  ASSERT_TRUE(store->load_session("keyed", &loaded).is_ok());
  EXPECT_EQ(loaded.keys.editor, keys.editor);
  EXPECT_EQ(loaded.keys.viewer, keys.viewer);
  ASSERT_TRUE(store->load_session("open", &loaded).is_ok());
  EXPECT_TRUE(loaded.keys.empty());
  EXPECT_EQ(store->load_session("long", &loaded).code(), StoreCode::kNotFound);
}

TEST_P(StoreConformance, EventsRoundTripByteExact) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "cube").is_ok());

  // singles, then a batch; payloads with NULs, every byte value, and an empty one
  std::vector<std::string> expected = {all_byte_values(), std::string("\0\0\0", 3), "", "plain"};
  for (std::size_t i = 0; i < expected.size(); ++i) {
    ASSERT_TRUE(append_one(*store, "s", static_cast<std::int64_t>(i + 1), expected[i]).is_ok());
  }
  std::vector<std::string> batch;
  for (std::int64_t seq = 5; seq <= 14; ++seq) batch.push_back(payload_for(seq));
  ASSERT_TRUE(store->append_events("s", 5, batch).is_ok());
  expected.insert(expected.end(), batch.begin(), batch.end());
  EXPECT_EQ(last_seq_of(*store, "s"), 14);

  std::vector<Event> events;
  ASSERT_TRUE(read_all(*store, "s", 0, &events).is_ok());
  ASSERT_EQ(events.size(), expected.size());
  for (std::size_t i = 0; i < events.size(); ++i) {
    EXPECT_EQ(events[i].seq, static_cast<std::int64_t>(i + 1));
    EXPECT_EQ(events[i].payload, expected[i]) << "seq " << i + 1;
  }

  // the tail after a snapshot point, in order
  ASSERT_TRUE(read_all(*store, "s", 10, &events).is_ok());
  ASSERT_EQ(events.size(), 4u);
  EXPECT_EQ(events.front().seq, 11);
  EXPECT_EQ(events.back().payload, expected[13]);
  ASSERT_TRUE(read_all(*store, "s", 14, &events).is_ok());
  EXPECT_TRUE(events.empty());

  // a visitor may stop early
  std::vector<std::int64_t> seen;
  ASSERT_TRUE(store
                  ->read_events("s", 2,
                                [&](std::int64_t seq, std::string_view payload) {
                                  EXPECT_EQ(payload, expected[static_cast<std::size_t>(seq - 1)]);
                                  seen.push_back(seq);
                                  return seen.size() < 3;
                                })
                  .is_ok());
  EXPECT_EQ(seen, (std::vector<std::int64_t>{3, 4, 5}));

  EXPECT_EQ(read_all(*store, "other", 0, &events).code(), StoreCode::kNotFound);
}

TEST_P(StoreConformance, GapsAndDuplicatesAreRefusedAndNothingIsWritten) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "cube").is_ok());
  ASSERT_TRUE(append_one(*store, "s", 1, "one").is_ok());
  ASSERT_TRUE(append_one(*store, "s", 2, "two").is_ok());

  Status st = append_one(*store, "s", 2, "two again");
  EXPECT_EQ(st.code(), StoreCode::kAlreadyExists) << st.message();
  st = append_one(*store, "s", 1, "one again");
  EXPECT_EQ(st.code(), StoreCode::kAlreadyExists) << st.message();
  st = append_one(*store, "s", 4, "gap");
  EXPECT_EQ(st.code(), StoreCode::kFailedPrecondition) << st.message();
  EXPECT_NE(st.message().find("expected 3"), std::string::npos) << st.message();
  EXPECT_EQ(append_one(*store, "s", 0, "zero").code(), StoreCode::kInvalidArgument);
  EXPECT_EQ(append_one(*store, "s", -5, "neg").code(), StoreCode::kInvalidArgument);
  // batches: overlapping the log, after a gap, and one with an oversized member
  const std::vector<std::string> overlap = {"b", "c", "d"};
  EXPECT_EQ(store->append_events("s", 2, overlap).code(), StoreCode::kAlreadyExists);
  EXPECT_EQ(store->append_events("s", 5, overlap).code(), StoreCode::kFailedPrecondition);
  const std::vector<std::string> with_huge = {"ok", std::string(kMaxPayloadBytes + 1, 'x')};
  EXPECT_EQ(store->append_events("s", 3, with_huge).code(), StoreCode::kResourceExhausted);
  EXPECT_EQ(append_one(*store, "nope", 1, "x").code(), StoreCode::kNotFound);
  // an empty batch writes nothing but still checks the seq
  EXPECT_TRUE(store->append_events("s", 3, std::vector<std::string>{}).is_ok());
  EXPECT_EQ(store->append_events("s", 7, std::vector<std::string>{}).code(),
            StoreCode::kFailedPrecondition);

  EXPECT_EQ(last_seq_of(*store, "s"), 2);
  std::vector<Event> events;
  ASSERT_TRUE(read_all(*store, "s", 0, &events).is_ok());
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[0].payload, "one");
  EXPECT_EQ(events[1].payload, "two");

  // and the log continues where it was
  ASSERT_TRUE(store->append_events("s", 3, overlap).is_ok());
  EXPECT_EQ(last_seq_of(*store, "s"), 5);
}

TEST_P(StoreConformance, ReopenedStoreHasEverything) {
  const std::string base = all_byte_values();
  {
    auto store = open_store();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->create_session("a", "alpha", "mesh", base).is_ok());
    ASSERT_TRUE(store->create_session("b", "beta", "primitive", "torus").is_ok());
    for (std::int64_t seq = 1; seq <= 20; ++seq) {
      ASSERT_TRUE(append_one(*store, "a", seq, payload_for(seq)).is_ok());
    }
    ASSERT_TRUE(store->put_checkpoint("a", 12, "snapshot@12").is_ok());
    ASSERT_TRUE(append_one(*store, "b", 1, "b1").is_ok());
    ASSERT_TRUE(store->close_session("b").is_ok());
  }
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  std::vector<SessionInfo> list;
  ASSERT_TRUE(store->list_sessions(&list).is_ok());
  ASSERT_EQ(list.size(), 2u);
  for (const auto& s : list) {
    if (s.id == "a") {
      EXPECT_EQ(s.name, "alpha");
      EXPECT_EQ(s.last_seq, 20);
      EXPECT_FALSE(s.closed);
    } else {
      EXPECT_EQ(s.id, "b");
      EXPECT_EQ(s.last_seq, 1);
      EXPECT_TRUE(s.closed);
    }
  }
  StoredSession loaded;
  ASSERT_TRUE(store->load_session("a", &loaded).is_ok());
  EXPECT_EQ(loaded.base, base);
  EXPECT_EQ(loaded.info.last_seq, 20);

  // restart recovery as the server does it: newest snapshot, then the events after it
  std::optional<Checkpoint> snap;
  ASSERT_TRUE(store->latest_checkpoint("a", &snap).is_ok());
  ASSERT_TRUE(snap.has_value());
  EXPECT_EQ(snap->seq, 12);
  EXPECT_EQ(snap->payload, "snapshot@12");
  std::vector<Event> tail;
  ASSERT_TRUE(read_all(*store, "a", snap->seq, &tail).is_ok());
  ASSERT_EQ(tail.size(), 8u);
  for (std::size_t i = 0; i < tail.size(); ++i) {
    EXPECT_EQ(tail[i].seq, static_cast<std::int64_t>(13 + i));
    EXPECT_EQ(tail[i].payload, payload_for(tail[i].seq));
  }
  // the log continues after a restart
  EXPECT_TRUE(append_one(*store, "a", 21, "after restart").is_ok());
  EXPECT_EQ(append_one(*store, "b", 2, "closed").code(), StoreCode::kFailedPrecondition);
}

TEST_P(StoreConformance, CheckpointsKeepTheNewestTwo) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "cube").is_ok());
  ASSERT_TRUE(store->create_session("t", "n", "primitive", "cube").is_ok());
  std::optional<Checkpoint> snap;
  ASSERT_TRUE(store->latest_checkpoint("s", &snap).is_ok());
  EXPECT_FALSE(snap.has_value());

  for (std::int64_t seq = 1; seq <= 10; ++seq) {
    ASSERT_TRUE(append_one(*store, "s", seq, payload_for(seq)).is_ok());
  }
  ASSERT_TRUE(append_one(*store, "t", 1, "t1").is_ok());
  ASSERT_TRUE(store->put_checkpoint("t", 1, "t@1").is_ok());  // another session's, untouched

  EXPECT_EQ(store->put_checkpoint("s", 11, "beyond").code(), StoreCode::kFailedPrecondition);
  const std::string big_snapshot = all_byte_values() + all_byte_values();
  ASSERT_TRUE(store->put_checkpoint("s", 0, "base").is_ok());
  ASSERT_TRUE(store->put_checkpoint("s", 3, "s@3").is_ok());
  ASSERT_TRUE(store->put_checkpoint("s", 6, "s@6").is_ok());
  ASSERT_TRUE(store->put_checkpoint("s", 9, big_snapshot).is_ok());
  EXPECT_EQ(store->put_checkpoint("s", 5, "backwards").code(), StoreCode::kFailedPrecondition);

  ASSERT_TRUE(store->latest_checkpoint("s", &snap).is_ok());
  ASSERT_TRUE(snap.has_value());
  EXPECT_EQ(snap->seq, 9);
  EXPECT_EQ(snap->payload, big_snapshot);
  EXPECT_GT(snap->created_at_ms, 0);
  // the fallback: the older kept snapshot
  ASSERT_TRUE(store->latest_checkpoint("s", &snap, 8).is_ok());
  ASSERT_TRUE(snap.has_value());
  EXPECT_EQ(snap->seq, 6);
  EXPECT_EQ(snap->payload, "s@6");
  ASSERT_TRUE(store->latest_checkpoint("s", &snap, 5).is_ok());
  EXPECT_FALSE(snap.has_value());  // 0 and 3 were pruned

  // the same seq replaces, still two kept
  ASSERT_TRUE(store->put_checkpoint("s", 9, "s@9 again").is_ok());
  ASSERT_TRUE(store->latest_checkpoint("s", &snap).is_ok());
  EXPECT_EQ(snap->payload, "s@9 again");
  ASSERT_TRUE(store->latest_checkpoint("s", &snap, 8).is_ok());
  ASSERT_TRUE(snap.has_value());
  EXPECT_EQ(snap->seq, 6);  // still the two newest
  ASSERT_TRUE(store->latest_checkpoint("t", &snap).is_ok());
  ASSERT_TRUE(snap.has_value());
  EXPECT_EQ(snap->payload, "t@1");
  EXPECT_EQ(store->latest_checkpoint("nope", &snap).code(), StoreCode::kNotFound);
}

TEST_P(StoreConformance, InvalidIdsAndOversizedPayloadsAreRefused) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  const std::string longest(kMaxIdLength, 'a');
  EXPECT_TRUE(is_valid_id(longest));
  EXPECT_TRUE(is_valid_id("Az09_-"));
  const std::vector<std::string> bad = {"",
                                        std::string(kMaxIdLength + 1, 'a'),
                                        "a/b",
                                        "../etc",
                                        "a b",
                                        "a.b",
                                        "caf\xC3\xA9",
                                        std::string("a\0b", 3),
                                        "a'; DROP TABLE sessions; --"};
  for (const auto& id : bad) {
    EXPECT_FALSE(is_valid_id(id)) << id;
    EXPECT_EQ(store->create_session(id, "n", "primitive", "x").code(), StoreCode::kInvalidArgument)
        << id;
    EXPECT_EQ(append_one(*store, id, 1, "x").code(), StoreCode::kInvalidArgument) << id;
    std::optional<Checkpoint> snap;
    EXPECT_EQ(store->latest_checkpoint(id, &snap).code(), StoreCode::kInvalidArgument) << id;
  }
  EXPECT_EQ(store->create_session("ok", "n", "bad kind", "x").code(), StoreCode::kInvalidArgument);
  EXPECT_EQ(
      store->create_session("ok", std::string(kMaxNameBytes + 1, 'n'), "primitive", "x").code(),
      StoreCode::kInvalidArgument);

  const std::string huge(kMaxPayloadBytes + 1, '\0');
  const Status st = store->create_session("ok", "n", "mesh", huge);
  EXPECT_EQ(st.code(), StoreCode::kResourceExhausted);
  EXPECT_NE(st.message().find(std::to_string(kMaxPayloadBytes)), std::string::npos) << st.message();
  std::vector<SessionInfo> list;
  ASSERT_TRUE(store->list_sessions(&list).is_ok());
  EXPECT_TRUE(list.empty());

  ASSERT_TRUE(store->create_session(longest, "n", "primitive", "x").is_ok());
  EXPECT_EQ(append_one(*store, longest, 1, huge).code(), StoreCode::kResourceExhausted);
  EXPECT_EQ(store->put_checkpoint(longest, 0, huge).code(), StoreCode::kResourceExhausted);
  EXPECT_EQ(last_seq_of(*store, longest), 0);
  // exactly the limit is accepted
  const std::string at_limit(kMaxPayloadBytes, '\x5a');
  ASSERT_TRUE(append_one(*store, longest, 1, at_limit).is_ok());
  std::vector<Event> events;
  ASSERT_TRUE(read_all(*store, longest, 0, &events).is_ok());
  ASSERT_EQ(events.size(), 1u);
  EXPECT_TRUE(events[0].payload == at_limit);
}

TEST_P(StoreConformance, CloseKeepsTheLogAndDeleteRemovesEverything) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "cube").is_ok());
  ASSERT_TRUE(store->create_session("keep", "n", "primitive", "cube").is_ok());
  ASSERT_TRUE(store->append_events("s", 1, std::vector<std::string>{"a", "b", "c"}).is_ok());
  ASSERT_TRUE(append_one(*store, "keep", 1, "k").is_ok());
  ASSERT_TRUE(store->put_checkpoint("s", 2, "s@2").is_ok());

  ASSERT_TRUE(store->close_session("s").is_ok());
  EXPECT_TRUE(store->close_session("s").is_ok());  // idempotent
  EXPECT_EQ(append_one(*store, "s", 4, "d").code(), StoreCode::kFailedPrecondition);
  std::vector<Event> events;
  ASSERT_TRUE(read_all(*store, "s", 0, &events).is_ok());
  EXPECT_EQ(events.size(), 3u);
  StoredSession loaded;
  ASSERT_TRUE(store->load_session("s", &loaded).is_ok());
  EXPECT_TRUE(loaded.info.closed);
  EXPECT_EQ(loaded.info.last_seq, 3);
  EXPECT_EQ(store->create_session("s", "n", "primitive", "cube").code(), StoreCode::kAlreadyExists);

  ASSERT_TRUE(store->delete_session("s").is_ok());
  EXPECT_EQ(store->delete_session("s").code(), StoreCode::kNotFound);
  EXPECT_EQ(store->close_session("s").code(), StoreCode::kNotFound);
  EXPECT_EQ(store->load_session("s", &loaded).code(), StoreCode::kNotFound);
  EXPECT_EQ(read_all(*store, "s", 0, &events).code(), StoreCode::kNotFound);
  ASSERT_TRUE(read_all(*store, "keep", 0, &events).is_ok());
  EXPECT_EQ(events.size(), 1u);  // "keep" untouched
  // the id is free again, with a fresh log and no snapshots
  ASSERT_TRUE(store->create_session("s", "n2", "primitive", "cube").is_ok());
  EXPECT_EQ(last_seq_of(*store, "s"), 0);
  ASSERT_TRUE(read_all(*store, "s", 0, &events).is_ok());
  EXPECT_TRUE(events.empty());
  std::optional<Checkpoint> snap;
  ASSERT_TRUE(store->latest_checkpoint("s", &snap).is_ok());
  EXPECT_FALSE(snap.has_value());
  EXPECT_TRUE(append_one(*store, "s", 1, "new").is_ok());
}

TEST_P(StoreConformance, SessionsOnSeveralThreadsShareOneStore) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  constexpr int kThreads = 4;
  constexpr int kEvents = 40;
  for (int t = 0; t < kThreads; ++t) {
    ASSERT_TRUE(store->create_session(thread_session_id(t), "n", "primitive", "x").is_ok());
  }
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      const std::string id = thread_session_id(t);
      for (std::int64_t seq = 1; seq <= kEvents; ++seq) {
        if (!append_one(*store, id, seq, payload_for(seq * (t + 1))).is_ok()) ++failures;
        StoredSession loaded;
        if (!store->load_session(id, &loaded).is_ok() || loaded.info.last_seq != seq) ++failures;
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(failures.load(), 0);
  for (int t = 0; t < kThreads; ++t) {
    std::vector<Event> events;
    ASSERT_TRUE(read_all(*store, thread_session_id(t), 0, &events).is_ok());
    ASSERT_EQ(events.size(), static_cast<std::size_t>(kEvents));
    for (const auto& e : events) EXPECT_EQ(e.payload, payload_for(e.seq * (t + 1)));
  }
}

TEST_P(StoreConformance, ARefusedBatchInAGroupCommitRefusesOnlyItself) {
  // threads append at once, so their batches share commits; one thread's batches are all
  // refused (a gap, then a duplicate): every other batch must still be stored, and the
  // refusals must be the ones the seq rule gives
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  constexpr int kThreads = 4;
  constexpr int kEvents = 60;
  for (int t = 0; t <= kThreads; ++t) {
    ASSERT_TRUE(store->create_session(thread_session_id(t), "n", "primitive", "x").is_ok());
  }
  ASSERT_TRUE(append_one(*store, thread_session_id(kThreads), 1, "one").is_ok());
  std::atomic<int> failures{0};
  std::vector<StoreCode> bad_codes;
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      const std::string id = thread_session_id(t);
      for (std::int64_t seq = 1; seq <= kEvents; seq += 2) {
        const std::vector<std::string> two = {payload_for(seq), payload_for(seq + 1)};
        if (!store->append_events(id, seq, two).is_ok()) ++failures;
      }
    });
  }
  threads.emplace_back([&] {
    const std::string id = thread_session_id(kThreads);
    for (int k = 0; k < kEvents; ++k) {
      bad_codes.push_back(append_one(*store, id, k % 2 == 0 ? 5 : 1, "bad").code());
    }
  });
  for (auto& th : threads) th.join();
  EXPECT_EQ(failures.load(), 0);
  for (int k = 0; k < kEvents; ++k) {
    EXPECT_EQ(bad_codes[k], k % 2 == 0 ? StoreCode::kFailedPrecondition : StoreCode::kAlreadyExists)
        << "bad append " << k;
  }
  for (int t = 0; t < kThreads; ++t) {
    std::vector<Event> events;
    ASSERT_TRUE(read_all(*store, thread_session_id(t), 0, &events).is_ok());
    ASSERT_EQ(events.size(), static_cast<std::size_t>(kEvents));
    for (const auto& e : events) EXPECT_EQ(e.payload, payload_for(e.seq));
  }
  std::vector<Event> bad;
  ASSERT_TRUE(read_all(*store, thread_session_id(kThreads), 0, &bad).is_ok());
  ASSERT_EQ(bad.size(), 1u);
  EXPECT_EQ(bad[0].payload, "one");
}

TEST_P(StoreConformance, AsyncAppendsCommitInOrderAndTheDestructorCommitsWhatIsQueued) {
  std::vector<StoreCode> codes(4, StoreCode::kInternal);
  std::atomic<int> called{0};
  {
    auto store = open_store();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->create_session("a", "n", "primitive", "x").is_ok());
    ASSERT_TRUE(store->create_session("b", "n", "primitive", "x").is_ok());
    const auto record = [&](int i) {
      return [&, i](Status s) {
        codes[static_cast<std::size_t>(i)] = s.code();
        ++called;
      };
    };
    store->append_events_async("a", 1, {payload_for(1), payload_for(2)}, record(0));
    store->append_events_async("b", 2, {payload_for(2)}, record(1));  // a gap: refused alone
    store->append_events_async("a", 3, {payload_for(3)}, record(2));
    store->append_events_async("a", 4, {payload_for(4), payload_for(5)}, record(3));
    // destroyed here, without waiting: what is queued is committed first
  }
  EXPECT_EQ(called.load(), 4);
  EXPECT_EQ(codes[0], StoreCode::kOk);
  EXPECT_EQ(codes[1], StoreCode::kFailedPrecondition);
  EXPECT_EQ(codes[2], StoreCode::kOk);
  EXPECT_EQ(codes[3], StoreCode::kOk);
  auto reopened = open_store();
  ASSERT_NE(reopened, nullptr);
  std::vector<Event> events;
  ASSERT_TRUE(read_all(*reopened, "a", 0, &events).is_ok());
  ASSERT_EQ(events.size(), 5u);
  for (const auto& e : events) EXPECT_EQ(e.payload, payload_for(e.seq));
  ASSERT_TRUE(read_all(*reopened, "b", 0, &events).is_ok());
  EXPECT_TRUE(events.empty());
}

TEST_P(StoreConformance, AsyncAppendRefusedByValidationCallsBackAtOnce) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  std::optional<StoreCode> code;
  store->append_events_async("bad id!", 1, {"x"}, [&](Status s) { code = s.code(); });
  ASSERT_TRUE(code.has_value());  // on this thread, before the call returned
  EXPECT_EQ(*code, StoreCode::kInvalidArgument);
  code.reset();
  store->append_events_async("s", 0, {"x"}, [&](Status s) { code = s.code(); });
  ASSERT_TRUE(code.has_value());
  EXPECT_EQ(*code, StoreCode::kInvalidArgument);
}

TEST_P(StoreConformance, SigkillMidStreamLosesNothingAcknowledged) {
  // note: SIGKILL tests the process-crash half of the durability promise (the OS keeps what
  // write() handed it); the power-loss half rests on the backend (SQLite: synchronous=FULL's
  // fsync per commit)
  std::uint64_t seed = std::random_device{}();
  if (const char* env = std::getenv("SCULPT_STORE_CRASH_SEED"))
    seed = std::strtoull(env, nullptr, 10);
  std::cout << "[ crash    ] seed " << seed << " (SCULPT_STORE_CRASH_SEED to repeat)\n";
  SCOPED_TRACE("seed " + std::to_string(seed));
  std::mt19937_64 rng(seed);

  constexpr std::int64_t kEvents = 4000;  // more than the child can append before the kill
  constexpr int kRounds = 4;
  {
    auto store = open_store();
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->create_session("crash", "n", "primitive", "cube").is_ok());
  }
  const auto ends = step_ends(kEvents);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  std::int64_t acked_total = 0;
  for (int round = 0; round < kRounds; ++round) {
    // each round starts from a fresh log, so every round kills a stream in progress
    {
      auto store = open_store();
      ASSERT_NE(store, nullptr);
      ASSERT_TRUE(store->delete_session("crash").is_ok());
      ASSERT_TRUE(store->create_session("crash", "n", "primitive", "cube").is_ok());
    }
    const std::int64_t kill_after = std::uniform_int_distribution<std::int64_t>(1, 150)(rng);
    int fds[2];
    ASSERT_EQ(::pipe(fds), 0);
    std::cout.flush();
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      ::close(fds[0]);
      crash_child(GetParam(), location(), kEvents, fds[1]);
    }
    ::close(fds[1]);

    // read reports until kill_after events were acknowledged, then kill mid-stream
    std::int64_t acked = 0;
    bool child_failed = false;
    auto read_one = [&](int timeout_ms) -> int {  // 1 read, 0 EOF, -1 timeout
      pollfd p{fds[0], POLLIN, 0};
      if (::poll(&p, 1, timeout_ms) <= 0) return -1;
      std::int64_t msg = 0;
      const ssize_t n = ::read(fds[0], &msg, sizeof msg);
      if (n == 0) return 0;
      if (n != static_cast<ssize_t>(sizeof msg)) return -1;
      if (msg <= 0) {
        child_failed = true;
      } else {
        EXPECT_EQ(msg, acked + 1) << "reports arrive in seq order";
        acked = msg;
      }
      return 1;
    };
    while (acked < kill_after && !child_failed && std::chrono::steady_clock::now() < deadline) {
      if (read_one(1000) != 1) break;
    }
    ::kill(pid, SIGKILL);
    int wstatus = 0;
    ASSERT_EQ(::waitpid(pid, &wstatus, 0), pid);
    // reports written before the kill are acknowledged too
    while (read_one(0) == 1) {
    }
    ::close(fds[0]);
    ASSERT_FALSE(child_failed) << "an append failed in the child";
    ASSERT_TRUE(WIFSIGNALED(wstatus) && WTERMSIG(wstatus) == SIGKILL)
        << "the child finished before the kill (status " << wstatus << ")";
    ASSERT_GE(acked, kill_after);

    // restart: every acknowledged event is there byte-exact, no gaps, nothing beyond the plan
    auto store = open_store();
    ASSERT_NE(store, nullptr);
    const std::int64_t last = last_seq_of(*store, "crash");
    std::cout << "[ crash    ] round " << round << ": killed after " << acked << " acknowledged, "
              << last << " stored\n";
    EXPECT_GE(last, acked);
    EXPECT_LE(last, kEvents);
    EXPECT_LE(last, acked + 3);
    // note: a commit may land just before the kill and its report not: one step at most
    EXPECT_TRUE(std::binary_search(ends.begin(), ends.end(), last))
        << "seq " << last << " ends no step: a batch was stored in part";
    std::vector<Event> events;
    ASSERT_TRUE(read_all(*store, "crash", 0, &events).is_ok());
    ASSERT_EQ(events.size(), static_cast<std::size_t>(last));
    for (std::size_t i = 0; i < events.size(); ++i) {
      ASSERT_EQ(events[i].seq, static_cast<std::int64_t>(i + 1));
      ASSERT_EQ(events[i].payload, payload_for(events[i].seq)) << "seq " << i + 1;
    }
    // and the log is writable again after the crash
    ASSERT_TRUE(append_one(*store, "crash", last + 1, payload_for(last + 1)).is_ok());
    acked_total += acked;
  }
  EXPECT_GT(acked_total, 0);
}

// --- leases and fences (store/session_store.h, "Many processes per store")

// Polls read_lease() until the lease is free by the store's clock; false after `limit`.
bool wait_until_free(SessionStore& store, const std::string& id, std::chrono::milliseconds limit) {
  const auto deadline = std::chrono::steady_clock::now() + limit;
  for (;;) {
    Lease l;
    if (!store.read_lease(id, &l).is_ok()) return false;
    if (!l.held()) return true;
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

TEST_P(StoreConformance, ALeaseIsHeldByOneOwnerAndEveryHoldingHasANewEpoch) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "x").is_ok());
  Lease l;
  ASSERT_TRUE(store->read_lease("s", &l).is_ok());
  EXPECT_TRUE(l.owner.empty());
  EXPECT_EQ(l.epoch, 0);
  EXPECT_FALSE(l.held());

  // free: taken with epoch 1, expiring a ttl after the store's now
  ASSERT_TRUE(store->acquire_lease("s", "r1", "10.0.0.1:50051", 60'000, &l).is_ok());
  EXPECT_EQ(l.owner, "r1");
  EXPECT_EQ(l.address, "10.0.0.1:50051");
  EXPECT_EQ(l.epoch, 1);
  EXPECT_TRUE(l.held());
  EXPECT_GE(l.expires_at_ms, l.now_ms + 59'000);
  EXPECT_LE(l.expires_at_ms, l.now_ms + 60'000);
  // the holder again: a new holding
  ASSERT_TRUE(store->acquire_lease("s", "r1", "10.0.0.1:50051", 60'000, &l).is_ok());
  EXPECT_EQ(l.epoch, 2);
  // another replica while it is held: refused, told who holds it and where
  const Status refused = store->acquire_lease("s", "r2", "10.0.0.2:50051", 60'000, &l);
  EXPECT_EQ(refused.code(), StoreCode::kNotOwner) << refused.message();
  EXPECT_NE(refused.message().find("r1"), std::string::npos) << refused.message();
  EXPECT_EQ(l.owner, "r1");
  EXPECT_EQ(l.address, "10.0.0.1:50051");
  EXPECT_EQ(l.epoch, 2);
  Lease now;
  ASSERT_TRUE(store->read_lease("s", &now).is_ok());
  EXPECT_EQ(now.owner, "r1");
  EXPECT_EQ(now.epoch, 2);
}

// A refused acquire is a request the holder hears of at its next renewal (it hands the
// session over: the proxy routes its clients to the asker now); the next holding clears it.
TEST_P(StoreConformance, ARefusedAcquireIsRecordedForTheHolderUntilTheNextHolding) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "x").is_ok());
  Lease l;
  ASSERT_TRUE(store->acquire_lease("s", "r1", "", 60'000, &l).is_ok());
  EXPECT_TRUE(l.wanted_by.empty());
  ASSERT_TRUE(store->renew_lease("s", "r1", l.epoch, 60'000, &l).is_ok());
  EXPECT_TRUE(l.wanted_by.empty()) << "nobody asked yet";
  EXPECT_EQ(store->acquire_lease("s", "r2", "", 60'000, &l).code(), StoreCode::kNotOwner);
  EXPECT_EQ(l.wanted_by, "r2");
  ASSERT_TRUE(store->renew_lease("s", "r1", 1, 60'000, &l).is_ok());
  EXPECT_EQ(l.wanted_by, "r2");
  EXPECT_LE(l.wanted_at_ms, l.now_ms);
  EXPECT_GE(l.wanted_at_ms, l.now_ms - 60'000);
  ASSERT_TRUE(store->release_lease("s", "r1", 1).is_ok());
  ASSERT_TRUE(store->acquire_lease("s", "r2", "", 60'000, &l).is_ok());
  EXPECT_TRUE(l.wanted_by.empty());
  EXPECT_EQ(l.wanted_at_ms, 0);
}

TEST_P(StoreConformance, RenewExtendsTheHoldingAndKeepsItsEpoch) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "x").is_ok());
  Lease taken;
  ASSERT_TRUE(store->acquire_lease("s", "r1", "a:1", 1'000, &taken).is_ok());
  Lease renewed;
  ASSERT_TRUE(store->renew_lease("s", "r1", taken.epoch, 60'000, &renewed).is_ok());
  EXPECT_EQ(renewed.epoch, taken.epoch);
  EXPECT_EQ(renewed.owner, "r1");
  EXPECT_EQ(renewed.address, "a:1");
  EXPECT_GE(renewed.expires_at_ms, taken.expires_at_ms + 58'000);
  Lease l;
  // the wrong epoch or the wrong owner is not the holding
  EXPECT_EQ(store->renew_lease("s", "r1", taken.epoch + 1, 60'000, &l).code(),
            StoreCode::kNotOwner);
  EXPECT_EQ(store->renew_lease("s", "r2", taken.epoch, 60'000, &l).code(), StoreCode::kNotOwner);
  EXPECT_EQ(l.owner, "r1");  // *out: the lease as it is
}

TEST_P(StoreConformance, AnExpiredLeaseIsTakenOverAndTheOldHolderCannotRenewIt) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "x").is_ok());
  Lease r1;
  ASSERT_TRUE(store->acquire_lease("s", "r1", "a:1", 150, &r1).is_ok());
  ASSERT_EQ(r1.epoch, 1);
  ASSERT_TRUE(wait_until_free(*store, "s", std::chrono::seconds(5)));
  // expired but not taken over: still r1's holding, renewable
  Lease l;
  ASSERT_TRUE(store->renew_lease("s", "r1", 1, 150, &l).is_ok());
  EXPECT_EQ(l.epoch, 1);
  EXPECT_TRUE(l.held());
  ASSERT_TRUE(wait_until_free(*store, "s", std::chrono::seconds(5)));
  Lease r2;
  ASSERT_TRUE(store->acquire_lease("s", "r2", "b:2", 60'000, &r2).is_ok());
  EXPECT_EQ(r2.owner, "r2");
  EXPECT_EQ(r2.epoch, 2);
  const Status late = store->renew_lease("s", "r1", 1, 60'000, &l);
  EXPECT_EQ(late.code(), StoreCode::kNotOwner) << late.message();
  EXPECT_EQ(l.owner, "r2");
  EXPECT_EQ(l.epoch, 2);
}

TEST_P(StoreConformance, AReleasedLeaseIsFreeAtOnceAndKeepsItsEpoch) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "x").is_ok());
  Lease l;
  ASSERT_TRUE(store->acquire_lease("s", "r1", "a:1", 60'000, &l).is_ok());
  // releasing a holding that is not the current one changes nothing
  ASSERT_TRUE(store->release_lease("s", "r2", 1).is_ok());
  ASSERT_TRUE(store->release_lease("s", "r1", 7).is_ok());
  ASSERT_TRUE(store->read_lease("s", &l).is_ok());
  EXPECT_TRUE(l.held());
  ASSERT_TRUE(store->release_lease("s", "r1", 1).is_ok());
  ASSERT_TRUE(store->read_lease("s", &l).is_ok());
  EXPECT_FALSE(l.held());
  EXPECT_EQ(l.epoch, 1);
  EXPECT_EQ(store->renew_lease("s", "r1", 1, 60'000, &l).code(), StoreCode::kNotOwner);
  ASSERT_TRUE(store->acquire_lease("s", "r2", "b:2", 60'000, &l).is_ok());
  EXPECT_EQ(l.owner, "r2");
  EXPECT_EQ(l.epoch, 2);
  ASSERT_TRUE(store->release_lease("s", "r1", 1).is_ok());  // taken over: ok, nothing done
  ASSERT_TRUE(store->read_lease("s", &l).is_ok());
  EXPECT_EQ(l.owner, "r2");
}

TEST_P(StoreConformance, AFencedAppendWithAStaleEpochStoresNothing) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "x").is_ok());
  Lease l;
  ASSERT_TRUE(store->acquire_lease("s", "r1", "", 60'000, &l).is_ok());
  const std::vector<std::string> two = {payload_for(1), payload_for(2)};
  ASSERT_TRUE(store->append_events("s", 1, two, 1).is_ok());
  ASSERT_TRUE(store->acquire_lease("s", "r1", "", 60'000, &l).is_ok());  // epoch 2
  const std::vector<std::string> next = {payload_for(3)};
  const Status stale = store->append_events("s", 3, next, 1);
  EXPECT_EQ(stale.code(), StoreCode::kNotOwner) << stale.message();
  // the fence is checked before the seq rule
  EXPECT_EQ(store->append_events("s", 9, next, 1).code(), StoreCode::kNotOwner);
  EXPECT_EQ(store->append_events("s", 3, next, 3).code(), StoreCode::kNotOwner);
  EXPECT_EQ(last_seq_of(*store, "s"), 2);
  std::optional<StoreCode> async_code;
  std::promise<void> called;
  store->append_events_async(
      "s", 3, {payload_for(3)},
      [&](Status s) {
        async_code = s.code();
        called.set_value();
      },
      1);
  called.get_future().wait();
  EXPECT_EQ(async_code, StoreCode::kNotOwner);
  EXPECT_EQ(last_seq_of(*store, "s"), 2);
  // the current epoch writes, and so does an unfenced writer
  ASSERT_TRUE(store->append_events("s", 3, next, 2).is_ok());
  ASSERT_TRUE(append_one(*store, "s", 4, payload_for(4)).is_ok());
  std::vector<Event> events;
  ASSERT_TRUE(read_all(*store, "s", 0, &events).is_ok());
  ASSERT_EQ(events.size(), 4u);
  for (const auto& e : events) EXPECT_EQ(e.payload, payload_for(e.seq));
  // a session never leased has epoch 0: any fence is stale
  ASSERT_TRUE(store->create_session("free", "n", "primitive", "x").is_ok());
  EXPECT_EQ(store->append_events("free", 1, next, 1).code(), StoreCode::kNotOwner);
}

TEST_P(StoreConformance, AFencedCheckpointWithAStaleEpochStoresNothing) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "x").is_ok());
  Lease l;
  ASSERT_TRUE(store->acquire_lease("s", "r1", "", 60'000, &l).is_ok());
  ASSERT_TRUE(append_one(*store, "s", 1, "e1").is_ok());
  ASSERT_TRUE(append_one(*store, "s", 2, "e2").is_ok());
  ASSERT_TRUE(store->put_checkpoint("s", 1, "at1", 1).is_ok());
  ASSERT_TRUE(store->release_lease("s", "r1", 1).is_ok());
  ASSERT_TRUE(store->acquire_lease("s", "r2", "", 60'000, &l).is_ok());  // epoch 2
  const Status stale = store->put_checkpoint("s", 2, "stale", 1);
  EXPECT_EQ(stale.code(), StoreCode::kNotOwner) << stale.message();
  std::optional<Checkpoint> cp;
  ASSERT_TRUE(store->latest_checkpoint("s", &cp).is_ok());
  ASSERT_TRUE(cp.has_value());
  EXPECT_EQ(cp->seq, 1);
  EXPECT_EQ(cp->payload, "at1");
  ASSERT_TRUE(store->put_checkpoint("s", 2, "at2", 2).is_ok());
  ASSERT_TRUE(store->latest_checkpoint("s", &cp).is_ok());
  ASSERT_TRUE(cp.has_value());
  EXPECT_EQ(cp->payload, "at2");
}

TEST_P(StoreConformance, ATakeoverRacingFencedAppendsLosesNoAcknowledgedEvent) {
  // r1's lease has expired (ttl 1 ms) but nobody took it, so its fenced appends still go in;
  // r2 takes it over while r1 keeps up to kInFlight async appends queued. Every append is
  // either acknowledged and in the log, or refused and absent: the acknowledged ones are a
  // prefix of the seqs, and all after it are refused for the fence
  auto store = open_store();
  auto other = open_store();  // r2 is another replica: its own store object
  ASSERT_NE(store, nullptr);
  ASSERT_NE(other, nullptr);
  constexpr int kRounds = 3;
  constexpr std::int64_t kInFlight = 16;
  constexpr std::int64_t kMaxEvents = 200'000;
  for (int round = 0; round < kRounds; ++round) {
    const std::string id = "race" + std::to_string(round);
    ASSERT_TRUE(store->create_session(id, "n", "primitive", "x").is_ok());
    Lease r1;
    ASSERT_TRUE(store->acquire_lease(id, "r1", "", 1, &r1).is_ok());
    std::mutex mu;
    std::condition_variable changed;
    std::vector<StoreCode> codes;  // by seq - 1, guarded by mu
    std::int64_t answered = 0;
    bool refused = false;
    std::thread takeover([&] {
      {
        std::unique_lock lock(mu);
        changed.wait(lock, [&] { return answered >= 50; });
      }
      Lease r2;
      EXPECT_TRUE(other->acquire_lease(id, "r2", "", 60'000, &r2).is_ok());
      EXPECT_EQ(r2.epoch, 2);
    });
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    std::int64_t queued = 0;
    for (;;) {
      {
        std::unique_lock lock(mu);
        changed.wait(lock, [&] { return queued - answered < kInFlight; });
        if (refused || queued == kMaxEvents || std::chrono::steady_clock::now() > deadline) break;
        codes.push_back(StoreCode::kInternal);
      }
      const std::int64_t seq = ++queued;
      store->append_events_async(
          id, seq, {payload_for(seq)},
          [&, seq](Status s) {
            std::lock_guard lock(mu);
            codes[static_cast<std::size_t>(seq - 1)] = s.code();
            refused = refused || !s.is_ok();
            ++answered;
            changed.notify_all();
          },
          r1.epoch);
    }
    {
      std::unique_lock lock(mu);
      ASSERT_TRUE(
          changed.wait_for(lock, std::chrono::seconds(30), [&] { return answered == queued; }));
    }
    takeover.join();
    ASSERT_TRUE(refused) << "no append was refused after the takeover";
    std::int64_t acked = 0;
    while (acked < queued && codes[static_cast<std::size_t>(acked)] == StoreCode::kOk) ++acked;
    for (std::int64_t i = acked; i < queued; ++i)
      EXPECT_EQ(codes[static_cast<std::size_t>(i)], StoreCode::kNotOwner) << "seq " << i + 1;
    std::vector<Event> events;
    ASSERT_TRUE(read_all(*other, id, 0, &events).is_ok());
    ASSERT_EQ(static_cast<std::int64_t>(events.size()), acked) << "round " << round;
    for (const auto& e : events) EXPECT_EQ(e.payload, payload_for(e.seq));
  }
}

TEST_P(StoreConformance, TwoStoreObjectsRacingForALeaseHaveOneWinner) {
  // two replicas on one location, each with its own store object, acquire at once
  auto a = open_store();
  auto b = open_store();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  constexpr int kRounds = 20;
  for (int round = 0; round < kRounds; ++round) {
    const std::string id = "lease" + std::to_string(round);
    ASSERT_TRUE(a->create_session(id, "n", "primitive", "x").is_ok());
    std::atomic<int> ready{0};
    Status sa, sb;
    Lease la, lb;
    const auto contend = [&](SessionStore& store, const char* owner, Status* st, Lease* l) {
      ++ready;
      while (ready.load() < 2) std::this_thread::yield();
      *st = store.acquire_lease(id, owner, owner, 60'000, l);
    };
    std::thread ta(contend, std::ref(*a), "ra", &sa, &la);
    std::thread tb(contend, std::ref(*b), "rb", &sb, &lb);
    ta.join();
    tb.join();
    ASSERT_NE(sa.is_ok(), sb.is_ok())
        << "round " << round << ": " << sa.message() << " / " << sb.message();
    const Lease& winner = sa.is_ok() ? la : lb;
    const Lease& loser = sa.is_ok() ? lb : la;
    EXPECT_EQ((sa.is_ok() ? sb : sa).code(), StoreCode::kNotOwner);
    EXPECT_EQ(winner.epoch, 1);
    EXPECT_EQ(loser.owner, winner.owner);  // the refusal names the winner
    EXPECT_EQ(loser.epoch, 1);
    Lease seen;
    ASSERT_TRUE(b->read_lease(id, &seen).is_ok());
    EXPECT_EQ(seen.owner, winner.owner);
  }
}

TEST_P(StoreConformance, LeasesAreDeletedWithTheirSession) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "x").is_ok());
  Lease l;
  ASSERT_TRUE(store->acquire_lease("s", "r1", "a:1", 60'000, &l).is_ok());
  ASSERT_TRUE(store->acquire_lease("s", "r1", "a:1", 60'000, &l).is_ok());
  ASSERT_TRUE(store->delete_session("s").is_ok());
  EXPECT_EQ(store->read_lease("s", &l).code(), StoreCode::kNotFound);
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "x").is_ok());
  ASSERT_TRUE(store->read_lease("s", &l).is_ok());
  EXPECT_EQ(l.epoch, 0);
  EXPECT_TRUE(l.owner.empty());
  ASSERT_TRUE(store->acquire_lease("s", "r2", "", 60'000, &l).is_ok());
  EXPECT_EQ(l.epoch, 1);
}

TEST_P(StoreConformance, LeasesOfAnUnknownSessionAreNotFound) {
  auto store = open_store();
  ASSERT_NE(store, nullptr);
  Lease l;
  EXPECT_EQ(store->acquire_lease("nope", "r1", "", 1'000, &l).code(), StoreCode::kNotFound);
  EXPECT_EQ(store->renew_lease("nope", "r1", 1, 1'000, &l).code(), StoreCode::kNotFound);
  EXPECT_EQ(store->release_lease("nope", "r1", 1).code(), StoreCode::kNotFound);
  EXPECT_EQ(store->read_lease("nope", &l).code(), StoreCode::kNotFound);
  EXPECT_EQ(append_one(*store, "nope", 1, "x").code(), StoreCode::kNotFound);
  const std::vector<std::string> one = {"x"};
  EXPECT_EQ(store->append_events("nope", 1, one, 1).code(), StoreCode::kNotFound);
  EXPECT_EQ(store->put_checkpoint("nope", 0, "x", 1).code(), StoreCode::kNotFound);
  // and bad arguments are refused before any lookup
  ASSERT_TRUE(store->create_session("s", "n", "primitive", "x").is_ok());
  EXPECT_EQ(store->acquire_lease("s", "bad owner", "", 1'000, &l).code(),
            StoreCode::kInvalidArgument);
  EXPECT_EQ(store->acquire_lease("s", "r1", "", 0, &l).code(), StoreCode::kInvalidArgument);
  EXPECT_EQ(
      store->acquire_lease("s", "r1", std::string(kMaxAddressBytes + 1, 'a'), 1'000, &l).code(),
      StoreCode::kInvalidArgument);
  EXPECT_EQ(store->renew_lease("s", "r1", 0, 1'000, &l).code(), StoreCode::kInvalidArgument);
}

}  // namespace
}  // namespace sculpt::store
