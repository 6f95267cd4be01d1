#pragma once
// `sculpt-server replay --store LOCATION --session ID`: a session's stored log replayed
// offline on its base, ignoring its checkpoints, the check that the log alone reproduces
// the mesh a server (or a cluster of them, docs/cluster.md) served. It rebases where the
// live session did: after the events that made a checkpoint due by count (--checkpoint-every,
// the server's rule) and at the log's rebase markers (the checkpoints by time).
//
// It also reads the log's lease epochs (LoggedEvent.lease_epoch): the holding of the replica
// that wrote each event. One owner at a time means the epochs never decrease along the seqs;
// the report lists each run of one epoch, and `owners_ordered` is false where they do.

#include <cstdint>
#include <iosfwd>
#include <string>

namespace sculpt::replay {

struct LogReplayOptions {
  std::string store;       // a store location (store/session_store.h, SessionStore::open)
  std::string session_id;  // the session to replay
  std::uint64_t checkpoint_every = 20'000;  // the serving server's --checkpoint-every
};

// Prints one JSON object on `out`: {"session", "events" (logged events applied),
// "rebases", "seq" (the last seq), "faces", "fingerprint" (hex, as GetSession reports it),
// "epochs": [{"epoch", "first_seq", "last_seq"}...], "owners_ordered"}. Returns 0, or 2 with
// one line on `err` when the store cannot be opened, the session is unknown, or its base or
// an event cannot be read.
int run_log_replay(const LogReplayOptions& options, std::ostream& out, std::ostream& err);

}  // namespace sculpt::replay
