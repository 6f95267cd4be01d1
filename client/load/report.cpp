#include "load/report.h"

#include <cinttypes>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <sstream>

namespace sculpt::load {

namespace {

std::string fmt(const char* format, ...) __attribute__((format(printf, 1, 2)));
std::string fmt(const char* format, ...) {
  char buf[512];
  va_list args;
  va_start(args, format);
  std::vsnprintf(buf, sizeof(buf), format, args);
  va_end(args);
  return buf;
}

// "12.3 kB", "4.56 MB" (decimal units, as bytes/s are usually quoted).
std::string human_bytes(double b) {
  if (b < 1e3) return fmt("%.0f B", b);
  if (b < 1e6) return fmt("%.1f kB", b / 1e3);
  if (b < 1e9) return fmt("%.2f MB", b / 1e6);
  return fmt("%.2f GB", b / 1e9);
}

std::string ms(double v) { return v < 10 ? fmt("%.2f", v) : fmt("%.1f", v); }

// --- a small JSON writer ------------------------------------------------------------------

class Json {
 public:
  Json& begin_object(const char* key = nullptr) { return open(key, '{'); }
  Json& end_object() { return close('}'); }
  Json& begin_array(const char* key = nullptr) { return open(key, '['); }
  Json& end_array() { return close(']'); }
  Json& value(const char* key, const std::string& s) {
    prefix(key);
    quote(s);
    return *this;
  }
  Json& value(const char* key, const char* s) { return value(key, std::string(s)); }
  Json& value(const char* key, bool b) {
    prefix(key);
    out_ << (b ? "true" : "false");
    return *this;
  }
  Json& value(const char* key, std::uint64_t n) {
    prefix(key);
    out_ << n;
    return *this;
  }
  Json& value(const char* key, int n) {
    prefix(key);
    out_ << n;
    return *this;
  }
  Json& value(const char* key, double d) {
    prefix(key);
    if (!std::isfinite(d)) {
      out_ << "null";
    } else {
      char buf[64];
      std::snprintf(buf, sizeof(buf), "%.6g", d);
      out_ << buf;
    }
    return *this;
  }
  Json& value(const char* key, const std::optional<double>& d) {
    if (d) return value(key, *d);
    prefix(key);
    out_ << "null";
    return *this;
  }
  std::string str() const { return out_.str() + "\n"; }

 private:
  Json& open(const char* key, char c) {
    prefix(key);
    out_ << c;
    first_.push_back(true);
    return *this;
  }
  Json& close(char c) {
    const bool empty = first_.back();
    first_.pop_back();
    if (!empty) out_ << '\n' << std::string(2 * first_.size(), ' ');
    out_ << c;
    return *this;
  }
  void prefix(const char* key) {
    if (!first_.empty()) {
      if (!first_.back()) out_ << ',';
      first_.back() = false;
      out_ << '\n' << std::string(2 * first_.size(), ' ');
    }
    if (key) {
      quote(key);
      out_ << ": ";
    }
  }
  void quote(const std::string& s) {
    out_ << '"';
    for (const char ch : s) {
      const auto c = static_cast<unsigned char>(ch);
      switch (c) {
        case '"':
          out_ << "\\\"";
          break;
        case '\\':
          out_ << "\\\\";
          break;
        case '\n':
          out_ << "\\n";
          break;
        case '\r':
          out_ << "\\r";
          break;
        case '\t':
          out_ << "\\t";
          break;
        default:
          if (c < 0x20) {
            char buf[8];
            std::snprintf(buf, sizeof(buf), "\\u%04x", c);
            out_ << buf;
          } else {
            out_ << ch;
          }
      }
    }
    out_ << '"';
  }

  std::ostringstream out_;
  std::vector<bool> first_;
};

void latency_json(Json& j, const char* key, const LatencySummary& l, bool histogram) {
  j.begin_object(key)
      .value("count", l.count)
      .value("min", l.min_ms)
      .value("mean", l.mean_ms)
      .value("p50", l.p50_ms)
      .value("p90", l.p90_ms)
      .value("p99", l.p99_ms)
      .value("p99_9", l.p999_ms)
      .value("max", l.max_ms);
  if (histogram) {
    // only the non-empty buckets; "le" null is the overflow bucket
    const std::vector<double>& bounds = histogram_bounds_ms();
    j.begin_array("histogram");
    for (std::size_t i = 0; i < l.counts.size(); ++i) {
      if (l.counts[i] == 0) continue;
      j.begin_object();
      if (i < bounds.size())
        j.value("le_ms", bounds[i]);
      else
        j.value("le_ms", std::optional<double>{});
      j.value("count", l.counts[i]).end_object();
    }
    j.end_array();
  }
  j.end_object();
}

void window_json(Json& j, const char* key, const WindowFigures& w) {
  j.begin_object(key)
      .value("seconds", w.seconds)
      .value("dabs_sent", w.counters.dabs_sent)
      .value("dabs_per_s", w.dabs_per_s)
      .value("deltas", w.counters.deltas)
      .value("deltas_per_s", w.deltas_per_s)
      .value("bytes_in", w.counters.bytes_in)
      .value("bytes_in_per_s", w.bytes_in_per_s)
      .value("bytes_out", w.counters.bytes_out)
      .value("bytes_out_per_s", w.bytes_out_per_s)
      .value("server_cpu_cores", w.server_cpu_cores)
      .value("load_cpu_cores", w.load_cpu_cores)
      .end_object();
}

std::string tools_text(const StrokeOptions& s) {
  std::string t;
  for (const auto tool : s.tools) {
    if (!t.empty()) t.push_back(',');
    t.append(tool_name(tool));
  }
  return t;
}

std::string range_text(const Range& r) { return fmt("%g-%g", r.min, r.max); }

}  // namespace

std::string format_table(const Report& r) {
  const Options& o = r.options;
  const WindowFigures& w = r.measured;
  std::ostringstream out;
  out << "sculpt-load: " << o.clients << (o.clients == 1 ? " client" : " clients") << " over "
      << o.sessions << (o.sessions == 1 ? " session" : " sessions") << ", " << fmt("%g", o.rate)
      << " dabs/s per client while stroking" << (o.ramp ? " (ramp start)" : "") << ", seed "
      << o.seed << ", server " << o.server << "\n";
  out << fmt("  load average            %.2f %.2f %.2f at start, %.2f %.2f %.2f at end\n",
             r.loadavg_start[0], r.loadavg_start[1], r.loadavg_start[2], r.loadavg_end[0],
             r.loadavg_end[1], r.loadavg_end[2]);
  if (!r.steps.empty()) {
    out << fmt("  sending time            %.2f s\n", w.seconds);
    out << fmt("  dabs sent               %" PRIu64 " (%.1f/s; %" PRIu64 " strokes)\n",
               r.totals.dabs_sent, w.dabs_per_s, r.totals.strokes);
    out << fmt("  dabs confirmed          %" PRIu64 " (named by a delta)\n",
               r.totals.dabs_confirmed);
    out << fmt("  deltas received         %" PRIu64 " (%.1f/s), %" PRIu64 " snapshots\n",
               r.totals.deltas, w.deltas_per_s, r.totals.snapshots);
    out << "  bytes in                " << human_bytes(static_cast<double>(r.totals.bytes_in))
        << " (" << human_bytes(w.bytes_in_per_s) << "/s)\n";
    out << "  bytes out               " << human_bytes(static_cast<double>(r.totals.bytes_out))
        << " (" << human_bytes(w.bytes_out_per_s) << "/s)\n";
    const LatencySummary& l = r.latency;
    out << "  latency ms              p50 " << ms(l.p50_ms) << "  p90 " << ms(l.p90_ms) << "  p99 "
        << ms(l.p99_ms) << "  p99.9 " << ms(l.p999_ms) << "  max " << ms(l.max_ms)
        << fmt("  (%" PRIu64 " dabs)\n", l.count);
    out << fmt("  schedule                %" PRIu64 " late dabs, %" PRIu64
               " missed slots, worst lag %.1f ms%s\n",
               r.totals.late_dabs, r.totals.missed_slots, r.totals.max_lag_ms,
               r.totals.missed_slots > 0 ? "  (the clients fell behind)" : "");
    if (w.server_cpu_cores)
      out << fmt("  server cpu              %.2f cores\n", *w.server_cpu_cores);
    out << fmt("  load cpu                %.2f cores (this process)\n", w.load_cpu_cores);
  }
  out << fmt("  errors                  %" PRIu64 "\n", r.errors);
  for (const auto& [kind, n] : r.errors_by_kind)
    out << fmt("    %-34s %" PRIu64 "\n", kind.c_str(), n);
  for (const std::string& s : r.error_samples) out << "    e.g. " << s << "\n";
  out << fmt("  replica mismatches      %d (%d replicas checked)\n", r.mismatches,
             r.replicas_checked);
  for (const SessionReport& s : r.sessions) {
    out << fmt("  session %-15s seq %" PRIu64 ", %" PRIu64 " faces, %d clients\n", s.id.c_str(),
               s.seq, s.faces, s.clients);
  }
  if (o.ramp) {
    out << fmt("\n  ramp: p99 bound %.1f ms, factor %.2f, %.0f s steps\n",
               o.effective_ramp_p99_ms(), o.ramp_factor, o.step_s);
    out << "  step  rate/client   dabs/s   p50 ms   p99 ms  p99.9 ms  errors  server cpu  "
           "sustained\n";
    for (const StepReport& s : r.steps) {
      out << fmt("  %4d  %11.1f  %7.1f  %7s  %7s  %8s  %6" PRIu64 "  %10s  %s\n", s.index,
                 s.rate_per_client, s.window.dabs_per_s, ms(s.latency.p50_ms).c_str(),
                 ms(s.latency.p99_ms).c_str(), ms(s.latency.p999_ms).c_str(), s.errors,
                 s.window.server_cpu_cores ? fmt("%.2f", *s.window.server_cpu_cores).c_str() : "-",
                 s.sustained ? "yes" : ("no: " + s.why).c_str());
    }
    if (r.best_step) {
      const StepReport& b = r.steps[static_cast<std::size_t>(*r.best_step)];
      out << fmt(
          "  highest sustained rate  %.1f dabs/s per client, %.1f dabs/s in total (p99 %s ms)\n",
          b.rate_per_client, b.window.dabs_per_s, ms(b.latency.p99_ms).c_str());
    } else {
      out << "  highest sustained rate  none (the first step broke the bound)\n";
    }
  }
  out << "  result                  " << (r.exit_code == 0 ? "OK" : "FAILED");
  for (const std::string& f : r.failures) out << "; " << f;
  out << "\n";
  return out.str();
}

std::string format_json(const Report& r) {
  const Options& o = r.options;
  Json j;
  j.begin_object();
  j.value("tool", "sculpt-load").value("report_version", 1).value("started_at", r.started_at);
  j.begin_object("config")
      .value("server", o.server)
      .value("clients", o.clients)
      .value("sessions", o.sessions)
      .value("base", o.session_ids.empty() ? o.base : std::string())
      .value("rate_per_client", o.rate)
      .value("duration_s", o.ramp ? std::optional<double>{} : o.effective_duration_s())
      .value("dabs_per_client", o.dabs ? static_cast<double>(*o.dabs) : std::optional<double>{})
      .value("seed", o.seed)
      .value("ramp", o.ramp)
      .value("max_p99_ms", o.max_p99_ms)
      .value("tools", tools_text(o.strokes))
      .value("radius", range_text(o.strokes.radius))
      .value("stroke_dabs", range_text(o.strokes.dabs_per_stroke))
      .value("pause_ms", range_text(o.strokes.pause_ms))
      .value("detail_per_radius", range_text(o.strokes.detail_per_radius))
      .value("dab_kind", dab_kind_name(o.strokes.dab_kind))
      .value("mirror", replica_mode_name(o.replica))  // note: the key predates "replica"
      .end_object();
  j.begin_object("machine");
  j.begin_array("loadavg_start");
  for (const double v : r.loadavg_start) j.value(nullptr, v);
  j.end_array();
  j.begin_array("loadavg_end");
  for (const double v : r.loadavg_end) j.value(nullptr, v);
  j.end_array();
  j.end_object();
  j.begin_object("result").value("ok", r.exit_code == 0).value("exit_code", r.exit_code);
  j.begin_array("failures");
  for (const std::string& f : r.failures) j.value(nullptr, f);
  j.end_array();
  j.end_object();
  const ClientCounters& t = r.totals;
  j.begin_object("totals")
      .value("clients_connected", r.clients_connected)
      .value("events_sent", t.events_sent)
      .value("dabs_sent", t.dabs_sent)
      .value("dabs_confirmed", t.dabs_confirmed)
      .value("strokes", t.strokes)
      .value("acks", t.acks)
      .value("event_errors", t.event_errors)
      .value("deltas", t.deltas)
      .value("snapshots", t.snapshots)
      .value("bytes_in", t.bytes_in)
      .value("bytes_out", t.bytes_out)
      .value("late_dabs", t.late_dabs)
      .value("missed_slots", t.missed_slots)
      .value("max_schedule_lag_ms", t.max_lag_ms)
      .value("errors", r.errors)
      .value("mismatches", r.mismatches)
      .value("mirrors_checked", r.replicas_checked)
      .end_object();
  window_json(j, "rates", r.measured);
  latency_json(j, "latency_ms", r.latency, true);
  j.begin_object("errors").value("total", r.errors);
  j.begin_object("by_kind");
  for (const auto& [kind, n] : r.errors_by_kind) j.value(kind.c_str(), n);
  j.end_object();
  j.begin_array("samples");
  for (const std::string& s : r.error_samples) j.value(nullptr, s);
  j.end_array();
  j.end_object();
  j.begin_array("sessions");
  for (const SessionReport& s : r.sessions) {
    j.begin_object()
        .value("id", s.id)
        .value("seq", s.seq)
        .value("faces", s.faces)
        .value("clients", s.clients)
        .value("mirrors_checked", s.replicas_checked)
        .value("mismatches", s.mismatches)
        .end_object();
  }
  j.end_array();
  if (o.ramp) {
    j.begin_object("ramp")
        .value("p99_bound_ms", o.effective_ramp_p99_ms())
        .value("factor", o.ramp_factor)
        .value("step_s", o.step_s);
    if (r.best_step) {
      const StepReport& b = r.steps[static_cast<std::size_t>(*r.best_step)];
      j.value("highest_sustained_rate_per_client", b.rate_per_client)
          .value("highest_sustained_dabs_per_s", b.window.dabs_per_s)
          .value("p99_at_highest_ms", b.latency.p99_ms);
    } else {
      j.value("highest_sustained_rate_per_client", std::optional<double>{})
          .value("highest_sustained_dabs_per_s", std::optional<double>{})
          .value("p99_at_highest_ms", std::optional<double>{});
    }
    j.begin_array("steps");
    for (const StepReport& s : r.steps) {
      j.begin_object().value("index", s.index).value("rate_per_client", s.rate_per_client);
      window_json(j, "window", s.window);
      latency_json(j, "latency_ms", s.latency, false);
      j.value("errors", s.errors)
          .value("unconfirmed", s.unconfirmed)
          .value("missed_slots", s.window.counters.missed_slots)
          .value("sustained", s.sustained)
          .value("why", s.why)
          .end_object();
    }
    j.end_array();
    j.end_object();
  }
  j.end_object();
  return j.str();
}

}  // namespace sculpt::load
