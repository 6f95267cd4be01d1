#include <algorithm>
#include <utility>

#include "session/session.h"
#include "telemetry/log.h"

namespace sculpt::session {
namespace {

using telemetry::Level;
using telemetry::log;

}  // namespace

void Session::flush() {
  settle();
  start_flush(/*wait=*/true);
}

void Session::flush_async() {
  if (in_flight_ && !land_if_done()) {
    work_pending_ = true;  // on_done() starts the next one
    return;
  }
  start_flush(/*wait=*/false);
}

// note: on_done() is queued behind whatever the strand has to do; a strand with a
// backlog of events lands the flush here instead (once its append and encode are done), so
// its acks do not wait for the backlog
bool Session::land_if_done() {
  {
    std::lock_guard lock(in_flight_->mutex);
    if (!in_flight_->done) return false;
  }
  const std::shared_ptr<Publication> pub = std::move(in_flight_);
  in_flight_.reset();
  land(*pub);
  return true;
}

void Session::start_flush(bool wait) {
  work_pending_ = false;
  last_flush_ = Clock::now();
  if (shut_down_ || store_failing_) return;
  auto pub = std::make_shared<Publication>();
  pub->seq = seq_;
  pub->acks = std::move(pending_acks_);
  pending_acks_.clear();
  pub->dab_arrivals = std::move(pending_dab_arrivals_);
  pending_dab_arrivals_.clear();
  pub->has_changes = seq_ != published_seq_ || sculptor_->mesh().has_dirty();
  if (pub->has_changes) {
    for (const auto& p : recipients()) {
      pub->recipients.emplace_back(p, std::move(p->tick_dabs_));
      p->tick_dabs_.clear();
    }
    prepare_changes(*pub);
  }
  // note: a re-grid publishes a snapshot of the mesh as it is, so it waits here
  const bool in_background = !wait && !pub->regrid && !pending_log_.empty();
  if (!in_background) chunks_.encode(pub->jobs);
  if (pending_log_.empty()) return land(*pub);
  const auto first_seq = static_cast<std::int64_t>(seq_ - pending_log_.size() + 1);
  std::vector<std::string> log_batch = std::move(pending_log_);
  pending_log_.clear();
  pub->handed_off = Clock::now();
  if (!in_background) {
    pub->status = store_.append_events(id_, first_seq, log_batch, lease_epoch_);
    pub->durable_at = Clock::now();
    return land(*pub);
  }
  in_flight_ = pub;
  pub->parts_pending = pub->jobs.empty() ? 1 : 2;
  if (!pub->jobs.empty()) {
    // note: the Draco work leaves the strand, which applies the next events meanwhile; a
    // big one in the pool's heavy lane, so that it never holds the other sessions up
    const bool heavy = ChunkCache::is_heavy(pub->jobs);
    pub->encode = ClaimableTask::post_urgent(
        pool_,
        [self = shared_from_this(), pub, heavy] {
          self->chunks_.encode(pub->jobs, heavy);
          finish_part(self, pub);
        },
        heavy);
  }
  store_.append_events_async(
      id_, first_seq, std::move(log_batch),
      [weak = weak_from_this(), pub](store::Status status) {
        {
          std::lock_guard lock(pub->mutex);
          pub->status = std::move(status);
          pub->durable_at = Clock::now();
        }
        finish_part(weak, pub);
      },
      lease_epoch_);
}

void Session::finish_part(const std::weak_ptr<Session>& weak,
                          const std::shared_ptr<Publication>& pub) {
  {
    std::lock_guard lock(pub->mutex);
    if (--pub->parts_pending > 0) return;
  }
  // note: posted before `done` is set, so a settle() that returns has seen the post happen
  // while the pool still runs
  if (auto self = weak.lock()) self->strand_->post_urgent([self, pub] { self->on_done(pub); });
  {
    std::lock_guard lock(pub->mutex);
    pub->done = true;
  }
  pub->finished.notify_all();
}

void Session::settle() {
  if (!in_flight_) return;
  const std::shared_ptr<Publication> pub = std::move(in_flight_);
  in_flight_.reset();
  // note: an encode no pool thread has started runs here (ClaimableTask)
  if (pub->encode) pub->encode->run_or_wait();
  {
    std::unique_lock lock(pub->mutex);
    pub->finished.wait(lock, [&] { return pub->done; });
  }
  land(*pub);
}

void Session::on_done(const std::shared_ptr<Publication>& pub) {
  if (in_flight_ != pub) return;  // settle() landed it already
  in_flight_.reset();
  // note: the writer set the status before posting this, so the strand's queue orders it
  land(*pub);
  // what was applied while the append ran goes now, unless more events wait on the strand
  // (the last of them flushes) or the session coalesces (the ticker flushes)
  if (work_pending_ && flush_due()) flush_async();
}

// note: a strand whose queue is empty has caught up with its arrivals: it flushes at once
// whatever its lag (a lag from waiting for a pool thread busy with other sessions is no
// backlog of its own, and coalescing would only delay its dabs); the effective tick spaces
// the flushes of a strand working through a backlog
bool Session::flush_due() const {
  return strand_->queued() == 0 || Clock::now() - last_flush_ >= effective_tick();
}

Clock::time_point Session::oldest_pending() const {
  const Clock::rep unpublished = oldest_unpublished_.load();
  Clock::time_point oldest =
      unpublished == 0 ? Clock::time_point::max() : Clock::time_point(Clock::duration(unpublished));
  std::lock_guard lock(queue_mutex_);
  return queued_ > 0 ? std::min(oldest, oldest_queued_) : oldest;
}

double Session::lag_seconds() const {
  const Clock::time_point oldest = oldest_pending();
  if (oldest == Clock::time_point::max()) return 0.0;
  return std::max(0.0, seconds_since(oldest));
}

// note: the lag is the age of the oldest event queued for the strand or dab applied and not
// yet published, so it counts the wait on the strand's queue as well as that for a flush;
// with an effective tick of lag / 2 a session that keeps up again halves its tick at every
// flush, back to the configured one
void Session::update_lag() {
  Clock::time_point oldest = Clock::time_point::max();
  if (in_flight_ && !in_flight_->dab_arrivals.empty()) oldest = in_flight_->dab_arrivals.front();
  if (!pending_dab_arrivals_.empty()) oldest = std::min(oldest, pending_dab_arrivals_.front());
  oldest_unpublished_ = oldest == Clock::time_point::max() ? 0 : oldest.time_since_epoch().count();
  oldest = oldest_pending();
  const Clock::duration lag =
      oldest == Clock::time_point::max() ? Clock::duration{0} : Clock::now() - oldest;
  const Clock::duration tick = options_.tick_period;
  effective_tick_ = std::clamp<Clock::duration>(lag / 2, tick, kMaxCoalescedTicks * tick).count();
  const bool busy = busy_ ? lag > options_.busy_lag / 2 : lag > options_.busy_lag;
  if (busy != busy_) {
    busy_ = busy;
    lag_ms_told_ = busy ? static_cast<std::uint32_t>(
                              std::chrono::duration_cast<std::chrono::milliseconds>(lag).count())
                        : 0;
    presence_dirty_ = true;
    work_pending_ = true;
    log(Level::kInfo, busy ? "session busy" : "session caught up",
        {{"session", id_}, {"lag_ms", std::chrono::duration<double, std::milli>(lag).count()}});
  }
}

void Session::land(Publication& pub) {
  if (metrics_) metrics_->flushes.inc();
  if (metrics_ && pub.handed_off != Clock::time_point{})
    metrics_->store_append_seconds.observe(
        std::chrono::duration<double>(pub.durable_at - pub.handed_off).count());
  if (!pub.status) {
    // the flush's events and everything applied after them are refused
    pending_acks_.insert(pending_acks_.begin(), std::make_move_iterator(pub.acks.begin()),
                         std::make_move_iterator(pub.acks.end()));
    if (pub.status.code() == store::StoreCode::kNotOwner ||
        pub.status.code() == store::StoreCode::kUnavailable)
      return stop_serving_lost(pub.status);
    return reload_after_store_failure(from_store(pub.status));
  }
  if (pub.handed_off != Clock::time_point{}) store_wrote();
  for (const PendingAck& a : pub.acks) a.participant->outbox().push_ack(a.seq, a.client_seq);
  if (pub.regrid) {
    regrid_and_publish(pub);
  } else if (pub.has_changes) {
    publish(pub);
  }
  if (metrics_)
    for (const Clock::time_point t : pub.dab_arrivals)
      metrics_->dab_to_publish_seconds.observe(seconds_since(t));
  update_lag();
  if (presence_dirty_) send_presence();
  update_summary();
  maybe_checkpoint();  // nothing is in flight here: every caller took it out first
}

void Session::prepare_changes(Publication& pub) {
  const engine::ChunkChanges changes = sculptor_->mesh().drain_dirty();
  pub.jobs.reserve(changes.updated.size());
  for (const engine::ChunkId id : changes.updated) {
    bool outside = false;
    if (chunks_.extract(sculptor_->mesh(), id, pub.jobs.emplace_back(), &outside)) {
      // note: a dirty chunk whose change is below one quantization step (relaxation, the
      // normals of the brush's outer ring) would be encoded to what everyone holds
      if (!chunks_.unchanged(pub.jobs.back())) continue;
      pub.jobs.pop_back();
      if (metrics_) metrics_->chunk_encodes_skipped.inc();
      continue;
    }
    pub.jobs.pop_back();
    if (outside) {  // every chunk again, on a new grid, when the flush lands
      pub.regrid = true;
      pub.jobs.clear();
      pub.removed.clear();
      return;
    }
    // an alive chunk without faces is not a mesh: for a replica it is gone
    pub.removed.push_back(id);
  }
  pub.removed.insert(pub.removed.end(), changes.removed.begin(), changes.removed.end());
}

void Session::publish(Publication& pub) {
  std::vector<EncodedChunk> updates;
  std::vector<std::uint32_t> removed;
  chunks_.commit(pub.jobs, pub.removed, pub.seq, &updates, &removed);
  for (const auto& [p, dabs] : pub.recipients)
    p->outbox().push_changes(pub.seq, updates, removed, dabs);
  published_seq_ = pub.seq;
}

void Session::regrid_and_publish(Publication& pub) {
  chunks_.fit_grid(sculptor_->mesh());
  published_seq_ = seq_;  // the snapshot below is of the mesh at seq_ (nothing in flight)
  if (metrics_) metrics_->regrids.inc();
  log(Level::kInfo, "session re-gridded",
      {{"session", id_}, {"seq", seq_}, {"range", static_cast<double>(chunks_.grid().range)}});
  reencode_all();
  for (const auto& [p, dabs] : pub.recipients) p->outbox().push_changes(seq_, {}, {}, dabs);
}

void Session::reencode_all() {
  chunks_.reencode_all(sculptor_->mesh(), seq_);
  sculptor_->mesh().drain_dirty();
  const auto all = recipients();
  if (!all.empty()) {
    const auto snapshot = chunks_.snapshot(published_seq_);
    for (const auto& p : all) p->outbox().push_snapshot(snapshot);
    if (metrics_) metrics_->snapshots_sent.add(static_cast<std::uint64_t>(all.size()));
  }
}

}  // namespace sculpt::session
