#include "load/run.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <memory>
#include <thread>

#include "lib/session_client.h"
#include "load/latency.h"
#include "load/load_client.h"
#include "load/proc_stats.h"
#include "load/strokes.h"

namespace sculpt::load {

namespace v1 = sculpt::v1;
using std::chrono::milliseconds;

namespace {

std::atomic<bool> g_interrupted{false};

// How long before its first slot a phase is set up (threads started, counters read).
constexpr milliseconds kPhaseLead{50};
// An unbounded phase (--dabs without --duration) still needs a finite end time.
constexpr std::chrono::hours kForever{24 * 365};

milliseconds to_ms(double seconds) {
  return milliseconds(static_cast<std::int64_t>(std::ceil(seconds * 1000.0)));
}

std::string utc_now_iso() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string describe_status(const grpc::Status& s) {
  return std::string(client::status_code_name(s.error_code())) + " \"" + s.error_message() + "\"";
}

std::string human_rate(double bytes_per_s) {
  char buf[32];
  if (bytes_per_s < 1e3)
    std::snprintf(buf, sizeof(buf), "%.0f B/s", bytes_per_s);
  else if (bytes_per_s < 1e6)
    std::snprintf(buf, sizeof(buf), "%.1f kB/s", bytes_per_s / 1e3);
  else
    std::snprintf(buf, sizeof(buf), "%.2f MB/s", bytes_per_s / 1e6);
  return buf;
}

// The counters and CPU clocks at one instant.
struct Reading {
  Clock::time_point at;
  ClientCounters counters;
  std::optional<double> server_cpu_s;
  double self_cpu_s = 0.0;
};

class Coordinator {
 public:
  Coordinator(const Options& options, Report& report, std::ostream& progress, bool tty,
              std::ostream& err)
      : o_(options), report_(report), progress_(progress), tty_(tty), err_(err) {}

  int run();

 private:
  int fail(int code, const std::string& why) {
    err_ << "sculpt-load: " << why << "\n";
    report_.failures.push_back(why);
    return code;
  }
  int setup_sessions();
  int connect_clients();
  // Sends one phase on every client (one thread each) with the progress line meanwhile.
  WindowFigures send_phase(const Phase& phase, const std::string& label);
  // Waits (bounded) until every sent dab is confirmed or refused; returns the unconfirmed.
  std::uint64_t drain_dabs(Clock::time_point deadline);
  StepReport summarize_step(const Phase& phase, const WindowFigures& window,
                            std::uint64_t unconfirmed);
  void verify();
  void finish_clients();
  int decide();

  Reading read() const;
  WindowFigures window(const Reading& a, const Reading& b) const;
  void print_progress(const std::string& label, Clock::time_point phase_start, Reading& previous);
  ClientCounters sum_counters() const;
  std::vector<float> phase_samples(int index) const;

  const Options& o_;
  Report& report_;
  std::ostream& progress_;
  bool tty_;
  std::ostream& err_;

  RunContext context_;
  std::unique_ptr<client::SessionClient> control_;
  std::vector<std::string> session_ids_;
  std::vector<std::unique_ptr<LoadClient>> clients_;
  std::vector<int> phases_;  // indices of the phases sent
};

Reading Coordinator::read() const {
  Reading r;
  r.at = Clock::now();
  r.counters = sum_counters();
  if (o_.server_pid) r.server_cpu_s = process_cpu_seconds(*o_.server_pid);
  r.self_cpu_s = self_cpu_seconds();
  return r;
}

ClientCounters Coordinator::sum_counters() const {
  ClientCounters sum;
  for (const auto& c : clients_) sum += c->counters();
  return sum;
}

std::vector<float> Coordinator::phase_samples(int index) const {
  std::vector<float> all;
  for (const auto& c : clients_) {
    const std::vector<float> s = c->phase_samples(index);
    all.insert(all.end(), s.begin(), s.end());
  }
  return all;
}

WindowFigures Coordinator::window(const Reading& a, const Reading& b) const {
  WindowFigures w;
  w.seconds = std::chrono::duration<double>(b.at - a.at).count();
  w.counters = b.counters - a.counters;
  const double s = std::max(w.seconds, 1e-9);
  w.dabs_per_s = static_cast<double>(w.counters.dabs_sent) / s;
  w.deltas_per_s = static_cast<double>(w.counters.deltas) / s;
  w.bytes_in_per_s = static_cast<double>(w.counters.bytes_in) / s;
  w.bytes_out_per_s = static_cast<double>(w.counters.bytes_out) / s;
  if (a.server_cpu_s && b.server_cpu_s)
    w.server_cpu_cores = (*b.server_cpu_s - *a.server_cpu_s) / s;
  w.load_cpu_cores = (b.self_cpu_s - a.self_cpu_s) / s;
  return w;
}

int Coordinator::setup_sessions() {
  client::ChannelOptions channel_options;
  channel_options.tls = o_.tls;
  channel_options.ca_file = o_.ca_file;
  control_ = std::make_unique<client::SessionClient>(
      client::SessionClient::connect(o_.server, channel_options));
  control_->set_operator_token(o_.operator_token);
  for (std::size_t i = 0; i < o_.keys.size(); ++i) control_->set_key(o_.session_ids[i], o_.keys[i]);
  if (!control_->wait_connected(to_ms(o_.connect_timeout_s))) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), " within %g s", o_.connect_timeout_s);
    return fail(kExitUnreachable, "cannot reach the server at " + o_.server + buf);
  }
  const auto unreachable = [](const grpc::Status& s) {
    return s.error_code() == grpc::StatusCode::UNAVAILABLE ||
           s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED;
  };
  if (!o_.session_ids.empty()) {
    for (const std::string& id : o_.session_ids) {
      const auto info = control_->get_session(id);
      if (!info.ok()) {
        const int code = unreachable(info.status) ? kExitUnreachable
                         : info.status.error_code() == grpc::StatusCode::NOT_FOUND ||
                                 info.status.error_code() == grpc::StatusCode::INVALID_ARGUMENT
                             ? kExitUsage
                             : kExitFailed;
        return fail(code, "session " + id + ": " + describe_status(info.status));
      }
      session_ids_.push_back(id);
    }
    return kExitOk;
  }
  for (int i = 0; i < o_.sessions; ++i) {
    const std::string name =
        "sculpt-load seed " + std::to_string(o_.seed) + " #" + std::to_string(i + 1);
    const auto created = control_->create_session(name, o_.base);
    if (!created.ok()) {
      const int code = unreachable(created.status) ? kExitUnreachable
                       : created.status.error_code() == grpc::StatusCode::INVALID_ARGUMENT
                           ? kExitUsage
                           : kExitFailed;
      return fail(code,
                  "creating a session on " + o_.base + ": " + describe_status(created.status));
    }
    session_ids_.push_back(created.value.session_id());
  }
  return kExitOk;
}

int Coordinator::connect_clients() {
  const int m = static_cast<int>(session_ids_.size());
  for (int i = 0; i < o_.clients; ++i) {
    ClientSetup setup;
    setup.index = i;
    setup.target = o_.server;
    setup.tls = o_.tls;
    setup.ca_file = o_.ca_file;
    setup.session_id = session_ids_[static_cast<std::size_t>(i % m)];
    // note: the keys of created sessions are the control client's, remembered at creation
    setup.key = control_->key(setup.session_id);
    setup.operator_token = o_.operator_token;
    setup.seed = client_seed(o_.seed, static_cast<std::uint64_t>(i));
    setup.strokes = o_.strokes;
    setup.keep_replica =
        o_.replica == ReplicaMode::kAll || (o_.replica == ReplicaMode::kFirst && i < m);
    clients_.push_back(std::make_unique<LoadClient>(std::move(setup), context_));
  }
  // note: in parallel: each join waits for its snapshot, and a big session takes a while
  std::vector<JoinOutcome> outcomes(clients_.size(), JoinOutcome::kFailed);
  std::vector<std::string> messages(clients_.size());
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < clients_.size(); ++i) {
    threads.emplace_back([&, i] {
      outcomes[i] =
          clients_[i]->join(to_ms(o_.connect_timeout_s), to_ms(o_.drain_timeout_s), &messages[i]);
    });
  }
  for (std::thread& t : threads) t.join();
  int code = kExitOk;
  for (std::size_t i = 0; i < clients_.size(); ++i) {
    if (outcomes[i] == JoinOutcome::kOk) {
      ++report_.clients_connected;
      continue;
    }
    const int c = outcomes[i] == JoinOutcome::kUnreachable ? kExitUnreachable
                  : outcomes[i] == JoinOutcome::kRefused   ? kExitUsage
                                                           : kExitFailed;
    context_.errors.add(kStageSetup, "join", "client " + std::to_string(i) + ": " + messages[i]);
    if (code == kExitOk) {
      code = fail(c, "client " + std::to_string(i) + " (session " +
                         clients_[i]->setup().session_id + "): " + messages[i]);
    }
  }
  return code;
}

void Coordinator::print_progress(const std::string& label, Clock::time_point phase_start,
                                 Reading& previous) {
  const Reading now = read();
  const WindowFigures w = window(previous, now);
  std::vector<float> recent;
  for (const auto& c : clients_) {
    std::vector<float> r = c->take_recent();
    recent.insert(recent.end(), r.begin(), r.end());
  }
  std::sort(recent.begin(), recent.end());
  const double elapsed = std::chrono::duration<double>(now.at - phase_start).count();
  char line[400];
  std::snprintf(line, sizeof(line),
                "%s[%6.1fs] dabs %llu (%.0f/s)  deltas %.0f/s  p50 %.1f p99 %.1f ms  in %s  "
                "out %s  errors %llu%s",
                label.c_str(), elapsed, static_cast<unsigned long long>(now.counters.dabs_sent),
                w.dabs_per_s, w.deltas_per_s, quantile_sorted(recent, 0.5),
                quantile_sorted(recent, 0.99), human_rate(w.bytes_in_per_s).c_str(),
                human_rate(w.bytes_out_per_s).c_str(),
                static_cast<unsigned long long>(context_.errors.total()),
                now.counters.missed_slots > 0 ? "  BEHIND" : "");
  if (o_.progress) {
    if (tty_)
      progress_ << "\r" << line << "\033[K" << std::flush;
    else
      progress_ << line << "\n" << std::flush;
  }
  previous = now;
}

WindowFigures Coordinator::send_phase(const Phase& phase, const std::string& label) {
  context_.stage = phase.index;
  phases_.push_back(phase.index);
  std::atomic<int> running{static_cast<int>(clients_.size())};
  std::vector<std::thread> senders;
  const double n = static_cast<double>(clients_.size());
  for (std::size_t i = 0; i < clients_.size(); ++i) {
    senders.emplace_back([&, i] {
      // note: clients spread over one interval so that they do not send in lockstep
      clients_[i]->run_phase(phase, static_cast<double>(i) / n);
      running.fetch_sub(1);
    });
  }
  std::this_thread::sleep_until(phase.start);
  const Reading start = read();
  Reading previous = start;
  Clock::time_point next_tick = phase.start + std::chrono::seconds(1);
  bool stopped = false;
  while (running.load() > 0) {
    std::this_thread::sleep_for(milliseconds(20));
    if (g_interrupted.load() && !stopped) {
      for (const auto& c : clients_) c->stop();
      stopped = true;
    }
    if (Clock::now() >= next_tick) {
      print_progress(label, phase.start, previous);
      next_tick += std::chrono::seconds(1);
    }
  }
  for (std::thread& t : senders) t.join();
  const Reading end = read();
  if (o_.progress && tty_) progress_ << "\n" << std::flush;
  return window(start, end);
}

std::uint64_t Coordinator::drain_dabs(Clock::time_point deadline) {
  std::uint64_t unconfirmed = 0;
  for (const auto& c : clients_) {
    c->wait_confirmed(deadline);
    unconfirmed += c->pending_dabs();
  }
  return unconfirmed;
}

StepReport Coordinator::summarize_step(const Phase& phase, const WindowFigures& window,
                                       std::uint64_t unconfirmed) {
  StepReport s;
  s.index = phase.index;
  s.rate_per_client = phase.rate;
  s.window = window;
  std::vector<float> samples = phase_samples(phase.index);
  s.latency = summarize(samples);
  s.errors = context_.errors.in_stage(phase.index);
  s.unconfirmed = unconfirmed;
  const double bound = o_.effective_ramp_p99_ms();
  char why[160] = "";
  if (s.errors > 0) {
    std::snprintf(why, sizeof(why), "%llu errors", static_cast<unsigned long long>(s.errors));
  } else if (window.counters.missed_slots > 0) {
    std::snprintf(why, sizeof(why), "%llu slots missed (the clients fell behind)",
                  static_cast<unsigned long long>(window.counters.missed_slots));
  } else if (unconfirmed > 0) {
    std::snprintf(why, sizeof(why), "%llu dabs unconfirmed after the drain",
                  static_cast<unsigned long long>(unconfirmed));
  } else if (s.latency.count == 0) {
    std::snprintf(why, sizeof(why), "no dab confirmed");
  } else if (s.latency.p99_ms > bound) {
    std::snprintf(why, sizeof(why), "p99 %.1f ms > %.1f ms", s.latency.p99_ms, bound);
  }
  s.why = why;
  s.sustained = s.why.empty();
  return s;
}

void Coordinator::verify() {
  context_.stage = kStageVerify;
  const Clock::time_point deadline = Clock::now() + to_ms(o_.drain_timeout_s);
  for (const auto& c : clients_) c->end_open_stroke();
  for (const auto& c : clients_) {
    if (!c->wait_answered(deadline)) {
      context_.errors.add(kStageVerify, "unanswered",
                          "client " + std::to_string(c->setup().index) +
                              ": events without an Ack or EventError after the drain");
    }
  }
  for (const std::string& id : session_ids_) {
    SessionReport s;
    s.id = id;
    const auto info = control_->get_session(id);
    if (!info.ok()) {
      context_.errors.add(kStageVerify, "get_session", id + ": " + describe_status(info.status));
      report_.sessions.push_back(s);
      continue;
    }
    s.seq = info.value.seq();
    s.faces = info.value.faces();
    for (const auto& c : clients_) {
      if (c->setup().session_id != id) continue;
      ++s.clients;
      if (!c->wait_seq(s.seq, deadline)) {
        context_.errors.add(kStageVerify, "mirror_behind",
                            "client " + std::to_string(c->setup().index) + " at seq " +
                                std::to_string(c->seen_seq()) + ", session " + id + " at " +
                                std::to_string(s.seq));
        continue;
      }
      const std::optional<std::uint64_t> checksum = c->replica_checksum();
      if (!checksum) continue;
      ++s.replicas_checked;
      if (*checksum != info.value.mirror_checksum()) {
        ++s.mismatches;
        char buf[200];
        std::snprintf(buf, sizeof(buf),
                      "client %d: replica checksum %016llx, session %s %016llx at seq %llu",
                      c->setup().index, static_cast<unsigned long long>(*checksum), id.c_str(),
                      static_cast<unsigned long long>(info.value.mirror_checksum()),
                      static_cast<unsigned long long>(s.seq));
        err_ << "sculpt-load: mismatch: " << buf << "\n";
      }
    }
    report_.replicas_checked += s.replicas_checked;
    report_.mismatches += s.mismatches;
    report_.sessions.push_back(s);
  }
  for (const auto& c : clients_) {
    if (const std::uint64_t n = c->pending_dabs(); n > 0) {
      context_.errors.add(kStageVerify, "unconfirmed_dab",
                          "client " + std::to_string(c->setup().index) + ": " + std::to_string(n) +
                              " dabs never named by a delta",
                          n);
    }
  }
}

void Coordinator::finish_clients() {
  std::vector<std::thread> threads;
  for (const auto& c : clients_) {
    threads.emplace_back([&c] { c->finish(milliseconds(5000)); });
  }
  for (std::thread& t : threads) t.join();
}

int Coordinator::decide() {
  report_.errors = context_.errors.total();
  report_.errors_by_kind = context_.errors.by_kind();
  report_.error_samples = context_.errors.samples();
  int code = kExitOk;
  const auto failed = [&](const std::string& why) {
    report_.failures.push_back(why);
    code = kExitFailed;
  };
  if (g_interrupted.load()) failed("interrupted");
  if (report_.mismatches > 0)
    failed(std::to_string(report_.mismatches) + " replica checksum mismatches");
  if (o_.ramp) {
    // note: the step that breaks the bound ends the ramp; its errors are part of finding
    // the limit, not a failure of the run
    const std::uint64_t outside =
        context_.errors.in_stage(kStageSetup) + context_.errors.in_stage(kStageVerify);
    if (outside > 0) failed(std::to_string(outside) + " errors outside the ramp's steps");
    if (!report_.best_step) failed("no step sustained the bound");
  } else {
    if (report_.errors > 0) failed(std::to_string(report_.errors) + " errors");
    if (o_.max_p99_ms) {
      if (report_.latency.count == 0) {
        failed("no latency measured, --max-p99-ms cannot hold");
      } else if (report_.latency.p99_ms > *o_.max_p99_ms) {
        char buf[120];
        std::snprintf(buf, sizeof(buf), "p99 %.2f ms above --max-p99-ms %g", report_.latency.p99_ms,
                      *o_.max_p99_ms);
        failed(buf);
      }
    }
  }
  return code;
}

int Coordinator::run() {
  report_.options = o_;
  report_.started_at = utc_now_iso();
  report_.loadavg_start = load_average();
  const auto finish_early = [&](int code) {
    report_.loadavg_end = load_average();
    report_.errors = context_.errors.total();
    report_.errors_by_kind = context_.errors.by_kind();
    report_.error_samples = context_.errors.samples();
    report_.exit_code = code;
    return code;
  };
  if (int code = setup_sessions(); code != kExitOk) return finish_early(code);
  if (int code = connect_clients(); code != kExitOk) {
    finish_clients();
    return finish_early(code);
  }

  const Reading run_reading = read();
  if (!o_.ramp) {
    Phase phase;
    phase.index = 0;
    phase.rate = o_.rate;
    phase.start = Clock::now() + kPhaseLead;
    const std::optional<double> duration = o_.effective_duration_s();
    phase.end = phase.start + (duration ? std::chrono::duration_cast<Clock::duration>(
                                              std::chrono::duration<double>(*duration))
                                        : std::chrono::duration_cast<Clock::duration>(kForever));
    phase.max_dabs = o_.dabs.value_or(0);
    report_.measured = send_phase(phase, "");
    verify();
    report_.steps.push_back(summarize_step(phase, report_.measured, 0));
    std::vector<float> samples = phase_samples(0);
    report_.latency = summarize(samples);
  } else {
    double rate = o_.rate;
    for (int step = 0; step < o_.ramp_max_steps; ++step) {
      Phase phase;
      phase.index = step;
      phase.rate = rate;
      phase.start = Clock::now() + kPhaseLead;
      phase.end = phase.start + std::chrono::duration_cast<Clock::duration>(
                                    std::chrono::duration<double>(o_.step_s));
      char label[48];
      std::snprintf(label, sizeof(label), "step %d @ %.1f/s ", step, rate);
      const WindowFigures w = send_phase(phase, label);
      const std::uint64_t unconfirmed = drain_dabs(Clock::now() + to_ms(o_.drain_timeout_s));
      StepReport s = summarize_step(phase, w, unconfirmed);
      if (o_.progress) {
        char line[240];
        std::snprintf(
            line, sizeof(line),
            "step %d: %.1f dabs/s per client, %.1f dabs/s total, p50 %.1f ms, p99 %.1f ms: %s%s\n",
            step, rate, w.dabs_per_s, s.latency.p50_ms, s.latency.p99_ms,
            s.sustained ? "sustained" : "not sustained: ", s.why.c_str());
        progress_ << line << std::flush;
      }
      report_.steps.push_back(s);
      if (g_interrupted.load()) break;
      if (!s.sustained) break;
      report_.best_step = step;
      if (rate >= o_.ramp_max_rate) break;
      rate = std::min(rate * o_.ramp_factor, o_.ramp_max_rate);
    }
    report_.measured = window(run_reading, read());
    verify();
    std::vector<float> all;
    for (const int p : phases_) {
      std::vector<float> s = phase_samples(p);
      all.insert(all.end(), s.begin(), s.end());
    }
    report_.latency = summarize(all);
  }
  finish_clients();
  report_.totals = sum_counters();
  report_.loadavg_end = load_average();
  report_.exit_code = decide();
  return report_.exit_code;
}

}  // namespace

void interrupt_load() { g_interrupted.store(true); }

int run_load(const Options& options, Report& report, std::ostream& progress, bool progress_tty,
             std::ostream& err) {
  Coordinator coordinator(options, report, progress, progress_tty, err);
  return coordinator.run();
}

}  // namespace sculpt::load
