#include "session/outbox.h"

namespace sculpt::session {

namespace {
std::int64_t chunk_bytes(const v1::Snapshot& s) {
  std::int64_t n = 0;
  for (const v1::ChunkUpdate& u : s.chunks()) n += static_cast<std::int64_t>(u.draco().size());
  return n;
}
}  // namespace

Outbox::~Outbox() {
  std::lock_guard lock(mutex_);
  add_pending_locked(-pending_bytes_);
}

void Outbox::add_pending_locked(std::int64_t bytes) {
  pending_bytes_ += bytes;
  if (pending_gauge_ && bytes != 0) pending_gauge_->add(static_cast<double>(bytes));
}

void Outbox::push_joined(const v1::Joined& joined) {
  {
    std::lock_guard lock(mutex_);
    if (closed_) return;
    joined_ = joined;
    has_joined_ = true;
  }
  wake();
}

void Outbox::push_snapshot(std::shared_ptr<const v1::Snapshot> snapshot) {
  {
    std::lock_guard lock(mutex_);
    if (closed_) return;
    add_pending_locked(-pending_bytes_);
    snapshot_ = std::move(snapshot);
    add_pending_locked(chunk_bytes(*snapshot_));
    updates_.clear();
    removed_.clear();
    has_delta_ = false;
  }
  wake();
}

void Outbox::push_changes(std::uint64_t seq, const std::vector<EncodedChunk>& updates,
                          const std::vector<std::uint32_t>& removed,
                          const std::vector<std::uint64_t>& own_dabs) {
  {
    std::lock_guard lock(mutex_);
    if (closed_) return;
    for (const EncodedChunk& c : updates) {
      auto [it, inserted] = updates_.try_emplace(c.id, c);
      if (!inserted) {
        add_pending_locked(-static_cast<std::int64_t>(it->second.draco->size()));
        it->second = c;
      }
      add_pending_locked(static_cast<std::int64_t>(c.draco->size()));
      removed_.erase(c.id);
    }
    for (std::uint32_t id : removed) {
      if (const auto it = updates_.find(id); it != updates_.end()) {
        add_pending_locked(-static_cast<std::int64_t>(it->second.draco->size()));
        updates_.erase(it);
      }
      removed_.insert(id);
    }
    for (std::uint64_t d : own_dabs) dabs_.push_back(d);
    while (dabs_.size() > limits_.max_dabs) {
      dabs_.pop_front();
      ++dropped_;
    }
    delta_seq_ = std::max(delta_seq_, seq);
    has_delta_ = true;
  }
  wake();
}

void Outbox::push_ack(std::uint64_t seq, std::uint64_t client_seq) {
  {
    std::lock_guard lock(mutex_);
    if (closed_) return;
    v1::Ack& ack = acks_.emplace_back();
    ack.set_seq(seq);
    ack.set_client_seq(client_seq);
    while (acks_.size() > limits_.max_acks) {
      acks_.pop_front();
      ++dropped_;
    }
  }
  wake();
}

void Outbox::push_error(const engine::Status& error, std::uint64_t client_seq) {
  {
    std::lock_guard lock(mutex_);
    if (closed_) return;
    errors_.push_back({error, client_seq});
    while (errors_.size() > limits_.max_errors) {
      errors_.pop_front();
      ++dropped_;
    }
  }
  wake();
}

void Outbox::push_presence(std::shared_ptr<const v1::Presence> presence) {
  {
    std::lock_guard lock(mutex_);
    if (closed_) return;
    presence_ = std::move(presence);
  }
  wake();
}

void Outbox::close(engine::Status status) {
  {
    std::lock_guard lock(mutex_);
    if (closed_) return;
    closed_ = true;
    close_status_ = std::move(status);
  }
  wake();
}

void Outbox::set_wake(std::function<void()> wake) {
  {
    std::lock_guard lock(wake_mutex_);
    wake_ = std::move(wake);
  }
  this->wake();  // whatever was pushed before the connection was ready
}

void Outbox::clear_wake() {
  std::lock_guard lock(wake_mutex_);
  wake_ = nullptr;
}

void Outbox::wake() {
  std::lock_guard lock(wake_mutex_);
  if (wake_) wake_();
}

bool Outbox::empty_locked() const {
  return !has_joined_ && !snapshot_ && !has_delta_ && acks_.empty() && errors_.empty() &&
         !presence_;
}

bool Outbox::take(std::vector<v1::ServerMessage>& out, WireCode wire_code) {
  std::lock_guard lock(mutex_);
  if (empty_locked()) return false;
  add_pending_locked(-pending_bytes_);  // from here on the bytes are the connection's
  if (has_joined_) {
    *out.emplace_back().mutable_joined() = joined_;
    has_joined_ = false;
  }
  if (snapshot_) {
    *out.emplace_back().mutable_snapshot() = *snapshot_;
    snapshot_.reset();
  }
  if (has_delta_) {
    v1::Delta* d = out.emplace_back().mutable_delta();
    d->set_seq(delta_seq_);
    for (const auto& [id, c] : updates_) {
      v1::ChunkUpdate* u = d->add_updates();
      u->set_chunk_id(c.id);
      u->set_version(c.version);
      u->set_draco(*c.draco);
    }
    for (std::uint32_t id : removed_) d->add_removed_chunks(id);
    for (std::uint64_t dab : dabs_) d->add_dabs(dab);
    updates_.clear();
    removed_.clear();
    dabs_.clear();
    has_delta_ = false;
  }
  for (v1::Ack& a : acks_) *out.emplace_back().mutable_ack() = std::move(a);
  acks_.clear();
  for (const PendingError& e : errors_) {
    v1::EventError* error = out.emplace_back().mutable_error();
    error->set_code(wire_code(e.error.code()));
    error->set_message(e.error.message());
    error->set_client_seq(e.client_seq);
  }
  errors_.clear();
  if (presence_) {
    *out.emplace_back().mutable_presence() = *presence_;
    presence_.reset();
  }
  return true;
}

bool Outbox::finished(engine::Status* status) const {
  std::lock_guard lock(mutex_);
  if (!closed_ || !empty_locked()) return false;
  if (status) *status = close_status_;
  return true;
}

bool Outbox::closed() const {
  std::lock_guard lock(mutex_);
  return closed_;
}

std::size_t Outbox::pending_chunk_bytes() const {
  std::lock_guard lock(mutex_);
  return static_cast<std::size_t>(pending_bytes_);
}

std::uint64_t Outbox::dropped() const {
  std::lock_guard lock(mutex_);
  return dropped_;
}

}  // namespace sculpt::session
