#include "replay/log_replay.h"

#include <cstdio>
#include <ostream>
#include <string_view>
#include <vector>

#include "adapter/authored_history.h"
#include "engine/mesh/mesh_bytes.h"
#include "engine/sculptor.h"
#include "sculpt/v1/sculpt.pb.h"
#include "store/session_store.h"

namespace sculpt::replay {
namespace {

struct EpochRun {
  std::int64_t epoch = 0;
  std::int64_t first_seq = 0;
  std::int64_t last_seq = 0;
};

std::string hex64(std::uint64_t v) {
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(v));
  return text;
}

}  // namespace

int run_log_replay(const LogReplayOptions& options, std::ostream& out, std::ostream& err) {
  std::string error;
  const std::unique_ptr<store::SessionStore> store =
      store::SessionStore::open(options.store, &error);
  if (!store) {
    err << "sculpt-server: " << error << "\n";
    return 2;
  }
  store::StoredSession stored;
  if (store::Status s = store->load_session(options.session_id, &stored); !s) {
    err << "sculpt-server: " << s.message() << "\n";
    return 2;
  }
  engine::TriMesh base;
  if (engine::Status s = engine::decode_mesh_bytes(stored.base, base); !s) {
    err << "sculpt-server: session " << options.session_id << ": base unreadable: " << s.message()
        << "\n";
    return 2;
  }
  engine::Sculptor sculptor{engine::AdaptiveMesh(std::move(base))};
  adapter::AuthoredHistory history(sculptor.options().history_budget_bytes);

  std::uint64_t events = 0, rebases = 0;
  std::int64_t last_seq = 0, rebased_at = 0;
  std::vector<EpochRun> runs;
  bool ordered = true;
  std::string failed;
  const store::Status read =
      store->read_events(options.session_id, 0, [&](std::int64_t seq, std::string_view payload) {
        v1::LoggedEvent logged;
        if (!logged.ParseFromArray(payload.data(), static_cast<int>(payload.size()))) {
          failed = "event " + std::to_string(seq) + " is unreadable";
          return false;
        }
        last_seq = seq;
        if (runs.empty() || runs.back().epoch != logged.lease_epoch()) {
          if (!runs.empty() && logged.lease_epoch() < runs.back().epoch) ordered = false;
          runs.push_back({logged.lease_epoch(), seq, seq});
        }
        runs.back().last_seq = seq;
        if (!logged.rebase()) {
          // note: an event the live session refused was never logged; one logged applies again
          (void)history.apply(sculptor, logged.participant_id(), logged.author(), logged.event());
          ++events;
        }
        if (logged.rebase() ||
            (!sculptor.in_stroke() &&
             static_cast<std::uint64_t>(seq - rebased_at) >= options.checkpoint_every)) {
          if (engine::Status s = sculptor.rebase(); !s) {
            failed = "rebase at seq " + std::to_string(seq) + ": " + s.message();
            return false;
          }
          history.clear();
          rebased_at = seq;
          ++rebases;
        }
        return true;
      });
  if (!read) {
    err << "sculpt-server: " << read.message() << "\n";
    return 2;
  }
  if (!failed.empty()) {
    err << "sculpt-server: session " << options.session_id << ": " << failed << "\n";
    return 2;
  }
  out << "{\"session\":\"" << options.session_id << "\",\"events\":" << events
      << ",\"rebases\":" << rebases << ",\"seq\":" << last_seq
      << ",\"faces\":" << sculptor.mesh().n_live_faces() << ",\"fingerprint\":\""
      << hex64(sculptor.mesh().fingerprint()) << "\",\"epochs\":[";
  for (std::size_t i = 0; i < runs.size(); ++i)
    out << (i ? "," : "") << "{\"epoch\":" << runs[i].epoch
        << ",\"first_seq\":" << runs[i].first_seq << ",\"last_seq\":" << runs[i].last_seq << "}";
  out << "],\"owners_ordered\":" << (ordered ? "true" : "false") << "}\n";
  return 0;
}

}  // namespace sculpt::replay
