#!/usr/bin/env bash
# make bench, stated part: 1,000 simulated handhelds (metawall_stated_load, a second process)
# sending as fast as they can on loopback to a real metawall-stated, snapshot queries (each
# latching a new frame of all 1,000 devices) timed under that load. Goals on a 2-core machine:
# >= 200,000 signed packets/s accepted, every device's newest state in the snapshot, query p99
# <= 200 us. Baselines in the same run: the same load unsigned, and the queries without load.
# A third run paces the handhelds to 200,000 signed packets/s (METAWALL_BENCH_STATED_RATE): the
# query latency at the load the goal names, with the cores not saturated by the sender. A fourth
# run at that load asks for one frame over and over (--latched): bytes latched already, the round
# trip of the transport alone, the floor under the latching queries' figure. A fifth asks over
# stated's UNIX socket instead of TCP loopback.
#   tests/bench/stated.sh [BUILD_DIR]   (METAWALL_BENCH_STATED_SECONDS overrides the 5 s per run)
set -euo pipefail
build=${1:-build}
seconds=${METAWALL_BENCH_STATED_SECONDS:-5}
out=out/bench/stated
mkdir -p "$out"
tmp=$(mktemp -d /tmp/mw-stated-bench.XXXXXX)
stated_pid=
cleanup() {
  if [ -n "$stated_pid" ]; then kill "$stated_pid" 2>/dev/null || true; wait "$stated_pid" 2>/dev/null || true; fi
  rm -rf "$tmp"
}
trap cleanup EXIT

cat > "$tmp/wall.textproto" <<'WALL'
name: "bench" columns: 1 rows: 1 tile_width_px: 1920 tile_height_px: 1080
width_m: 2.0 height_m: 1.2 viewer_distance_m: 2.0
renderers { id: 0 }
compositors { id: 0 listen: "127.0.0.1:0" tiles { column: 0 row: 0 } }
stated { udp: "127.0.0.1:0" query: "tcp:127.0.0.1:0" }
WALL
"$build/bin/metawall_stated_load" --write-keys "$tmp/keys.txt" --devices 1000

# run MODE: starts a fresh stated (signed: with the keys), runs the load, prints its lines.
run() {
  local mode=$1; shift
  local keys=()
  case $mode in signed|paced*|latched|unix) keys=(--keys "$tmp/keys.txt") ;; esac
  rm -f "$tmp/ports"
  # The bench sends from 8 sockets at up to 200k+ packets/s in all: lift the per-source limit.
  # The wall file's TCP endpoint, and a UNIX socket beside it (the unix run asks there).
  METAWALL_LOG=error "$build/bin/metawall-stated" --wall "$tmp/wall.textproto" "${keys[@]}" \
    --rate-limit 0 --port-file "$tmp/ports" --query tcp:127.0.0.1:0 --query "unix:$tmp/q.sock" \
    --http 127.0.0.1:0 ${METAWALL_BENCH_STATED_ARGS:-} &
  stated_pid=$!
  for _ in $(seq 200); do [ -s "$tmp/ports" ] && break; sleep 0.05; done
  local udp query
  udp=$(sed -n 's/^udp=//p' "$tmp/ports")
  local transport=tcp
  [ "$mode" = unix ] && transport=unix
  query=$(sed -n 's/^query=//p' "$tmp/ports" | grep "^$transport:" | head -1)
  "$build/bin/metawall_stated_load" --udp "$udp" --query "$query" "${keys[@]}" \
    --seconds "$seconds" ${METAWALL_BENCH_STATED_LOAD_ARGS:-} "$@" | tee "$out/$mode.txt"
  # stated's own time per query (its /metrics histogram): the part of the round trip that is
  # stated's work rather than the kernel's and the scheduler's.
  python3 - "http://$(sed -n 's/^metrics=//p' "$tmp/ports")/metrics" >>"$out/$mode.txt" <<'PY'
import sys, urllib.request
text = urllib.request.urlopen(sys.argv[1], timeout=5).read().decode()
buckets = [(l.split('le="')[1].split('"')[0], float(l.split()[-1])) for l in text.splitlines()
           if l.startswith("metawall_stated_query_latency_seconds_bucket")]
total = buckets[-1][1]
for le, n in buckets:
    # The bounds are seconds; the report's keys stay in microseconds.
    us = round(float(le) * 1e6) if le != "+Inf" else None
    if us in (10, 20, 50):
        print(f"stated_own_le_{us}_us: {n / total if total else 0:.4f}")
PY
  kill "$stated_pid"; wait "$stated_pid" || true; stated_pid=
}

echo "== stated: latching a snapshot in-process =="
"$build/bin/metawall_state_bench" --benchmark_out="$out/state_bench.json" --benchmark_out_format=json \
  >/dev/null
python3 - "$out/state_bench.json" <<'PY'
import json, sys
b = {x["name"]: x for x in json.load(open(sys.argv[1]))["benchmarks"]}
latch, copy = b["BM_LatchSnapshot/1000"]["real_time"], b["BM_CopySnapshotBytes"]["real_time"]
print(f"stated latch of 1,000 devices: {latch:.1f} us, {latch/copy:.1f}x a copy of its "
      f"{b['BM_LatchSnapshot/1000']['bytes']:,.0f} bytes ({copy:.1f} us); 10 devices "
      f"{b['BM_LatchSnapshot/10']['real_time']:.2f} us")
PY

echo "== stated: 1,000 handhelds on loopback, ${seconds} s per run =="
rate=${METAWALL_BENCH_STATED_RATE:-200000}
run signed
run unsigned
# Three paced runs: a p99 on this shared machine moves with its neighbours; the median of three
# is the figure, the three are printed.
for i in 1 2 3; do run "paced$i" --rate "$rate"; done
run latched --rate "$rate" --latched
run unix --rate "$rate"
run no-load --no-load
python3 - "$out" <<'PY'
import sys
def read(name):
    return dict(l.split(": ", 1) for l in open(f"{sys.argv[1]}/{name}.txt").read().splitlines() if ": " in l)
s, u, n, l, x = read("signed"), read("unsigned"), read("no-load"), read("latched"), read("unix")
runs = sorted((read(f"paced{i}") for i in (1, 2, 3)), key=lambda r: float(r["query_p99_us"]))
p = runs[1]
acc, uacc = float(s["accepted_per_s"]), float(u["accepted_per_s"])
print(f"stated signed: {acc:,.0f} packets/s accepted (goal >= 200,000: {acc/200000:.2f} of it), "
      f"{acc/uacc:.2f} of the unsigned rate ({uacc:,.0f}/s); sent {float(s['sent_per_s']):,.0f}/s, "
      f"lost in the kernel {s['lost_in_kernel']}")
print(f"stated drops by reason (signed run):{s['dropped']}")
print(f"stated newest state per device in the snapshot, as the load stops: {s['newest_state_under_load']} "
      f"(signed; the kernel dropped {s['lost_in_kernel']} datagrams), {u['newest_state_under_load']} (unsigned; "
      f"{u['lost_in_kernel']}), paced: {', '.join(r['newest_state_under_load'] for r in runs)}; after one more "
      f"paced packet each: {s['newest_state_ok']} (signed), {u['newest_state_ok']} (unsigned)")
p50, p99, np99 = float(s["query_p50_us"]), float(s["query_p99_us"]), float(n["query_p99_us"])
print(f"stated snapshot query under load: p50 {p50:.0f} us, p99 {p99:.0f} us (goal <= 200 us: "
      f"{p99/200:.2f} of it); without load p50 {float(n['query_p50_us']):.0f} us, p99 {np99:.0f} us "
      f"(under load / no load: {p99/np99:.1f}x); {s['queries']} queries, each latching "
      f"{s['snapshot_bytes']} bytes of 1,000 devices; round trip to the response's last byte")
pp50, pp99 = float(p["query_p50_us"]), float(p["query_p99_us"])
print(f"stated snapshot query at {float(p['accepted_per_s']):,.0f} signed packets/s accepted "
      f"(handhelds paced to {float(p['sent_per_s']):,.0f}/s, {p['newest_state_ok']} newest states, "
      f"drops:{p['dropped']}): p50 {pp50:.0f} us, p99 {pp99:.0f} us (goal <= 200 us: {pp99/200:.2f} of it; "
      f"{pp99/np99:.1f}x the no-load p99); median of 3 runs, p99s "
      f"{', '.join(str(round(float(r['query_p99_us']))) for r in runs)} us")
own = [float(p[f"stated_own_le_{b}_us"]) for b in (10, 20, 50)]
print(f"stated's own time per query (to the answer's write; its /metrics histogram, median paced run): "
      f"{own[0]:.1%} within 10 us, {own[1]:.1%} within 20 us, {own[2]:.1%} within 50 us; "
      f"the rest of the round trip is the kernel's and the scheduler's")
lp99 = float(l["query_p99_us"])
print(f"stated query of a frame latched already (the transport alone, {int(l['last_response_bytes']):,} "
      f"bytes a response), same load: p50 {float(l['query_p50_us']):.0f} us, p99 {lp99:.0f} us; "
      f"latching queries' p99 is {pp99/lp99:.2f}x it")
print(f"stated snapshot query over the UNIX socket, same load: p50 {float(x['query_p50_us']):.0f} us, "
      f"p99 {float(x['query_p99_us']):.0f} us (one run; TCP loopback's median run above: p99 {pp99:.0f} us)")
print(f"stated snapshot parse on the client (protobuf, arena): p50 {float(s['client_parse_p50_us']):.0f} us per snapshot")
PY
