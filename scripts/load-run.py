#!/usr/bin/env python3
"""One sculpt-load run on a freshly started server, and what it cost the server.

  scripts/load-run.py SERVER_BINARY LOAD_BINARY [SERVER_FLAGS... --] LOAD_FLAGS...

Starts `SERVER_BINARY serve` on free loopback ports with an empty data directory, runs
`LOAD_BINARY --server ADDR --server-pid PID --json FILE --quiet LOAD_FLAGS...` against it,
stops the server and prints one JSON line: the load tool's figures (dabs/s, p50, p99, errors
by kind, mismatches, CPU cores) and the server's own per dab, from /proc/PID/stat and the
/metrics counters read before and after the run (docs/load.md):

  cpu_ms_per_dab    server CPU seconds x 1000 / dabs the server applied (robust to the
                    machine's other load, unlike wall-clock latencies)
  encodes_per_dab   chunk Draco encodes; skipped_per_dab: dirty chunks whose quantized
                    geometry had not changed; flushes_per_dab: log appends and deltas
  encode_ms, apply_ms, append_ms   means of the server's histograms (wall time)

Compare two builds by alternating them run for run in one sitting, and quote the load
average (`loadavg`, 1 minute, before -> after) beside every figure.
"""
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    server_bin, load_bin, args = sys.argv[1], sys.argv[2], sys.argv[3:]
    server_flags = []
    if '--' in args:
        i = args.index('--')
        server_flags, args = args[:i], args[i + 1:]
    data = tempfile.mkdtemp(prefix='sculpt-load-run-')
    server = subprocess.Popen(
        [server_bin, 'serve', '--grpc-port', '0', '--http-port', '0', '--data-dir', data,
         '--max-creates-per-hour', '0'] + server_flags,
        stderr=subprocess.PIPE, text=True)
    grpc = http = None
    deadline = time.time() + 30
    while time.time() < deadline and grpc is None:
        line = server.stderr.readline()
        if not line:
            break
        m = re.search(r'grpc=(\S+) http=(\S+)', line)
        if m:
            grpc, http = m.group(1), m.group(2)
    if grpc is None:
        server.kill()
        sys.exit('the server did not start')
    threading.Thread(target=lambda: [None for _ in server.stderr], daemon=True).start()

    def metrics():
        text = urllib.request.urlopen('http://%s/metrics' % http, timeout=10).read().decode()
        values = {}
        for line in text.splitlines():
            if line.startswith('#') or not line.strip():
                continue
            name, value = line.rsplit(' ', 1)
            try:
                values[name] = float(value)
            except ValueError:
                pass
        return values

    def cpu_seconds():
        fields = open('/proc/%d/stat' % server.pid).read().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')

    def loadavg():
        return open('/proc/loadavg').read().split()[0]

    report = os.path.join(data, 'load.json')
    m0, c0, la0 = metrics(), cpu_seconds(), loadavg()
    run = subprocess.run([load_bin, '--server', grpc, '--server-pid', str(server.pid), '--json',
                          report, '--quiet'] + args, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    c1, m1, la1 = cpu_seconds(), metrics(), loadavg()
    server.send_signal(signal.SIGTERM)
    server.wait(timeout=30)
    j = json.load(open(report))
    shutil.rmtree(data, ignore_errors=True)

    def delta(name):
        return m1.get(name, 0.0) - m0.get(name, 0.0)

    def mean_ms(histogram):
        return round(1000 * delta(histogram + '_sum') / max(1.0, delta(histogram + '_count')), 3)

    dabs = delta('sculpt_dabs_total')

    def per_dab(value):
        return round(value / dabs, 3) if dabs else None

    out = {
        'exit': run.returncode,
        'dabs_per_s': j['rates']['dabs_per_s'],
        'p50_ms': j['latency_ms']['p50'],
        'p99_ms': j['latency_ms']['p99'],
        'errors': j['totals']['errors'],
        'errors_by_kind': j['errors'].get('by_kind'),
        'mismatches': j['totals']['mismatches'],
        'server_cores': j['rates'].get('server_cpu_cores'),
        'load_cores': j['rates'].get('load_cpu_cores'),
        'dabs_applied': dabs,
        'cpu_ms_per_dab': per_dab(1000 * (c1 - c0)),
        'encodes_per_dab': per_dab(delta('sculpt_chunks_encoded_total')),
        'skipped_per_dab': per_dab(delta('sculpt_chunk_encodes_skipped_total')),
        'flushes_per_dab': per_dab(delta('sculpt_store_append_seconds_count')),
        'encode_ms': mean_ms('sculpt_chunk_encode_seconds'),
        'apply_ms': mean_ms('sculpt_dab_apply_seconds'),
        'append_ms': mean_ms('sculpt_store_append_seconds'),
        'loadavg': la0 + '->' + la1,
    }
    if j.get('ramp'):
        ramp = j['ramp']
        out['ramp'] = {k: ramp.get(k) for k in ('highest_sustained_rate_per_client',
                                                'highest_sustained_dabs_per_s',
                                                'p99_at_highest_ms')}
        out['ramp_steps'] = [[s['rate_per_client'], s['window'].get('dabs_per_s'),
                              s['latency_ms']['p99'], s['sustained'], s.get('why')]
                             for s in ramp['steps']]
    print(json.dumps(out))


if __name__ == '__main__':
    main()
