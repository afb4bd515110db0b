#!/usr/bin/env bash
# HTTP load test: wrk against `mcoo serve` on maps of 1e4 and 1e5 objects
# (512-d embeddings, written by query_bench --write-only), for
#   GET  /api/v1/search?q=...&k=10       text search (label method)
#   POST /api/v1/search {"embedding"}    embedding search (HNSW kNN)
#   GET  /api/v1/nodes?type=object&limit=100
# Prints requests/s, p50/p99 latency, errors (non-2xx, socket errors and
# timeouts) and the server's resident memory sampled over each run.
#
# Usage: [BUILD=build] [SIZES="10000 100000"] [DURATION=60] [CONNECTIONS=64]
#        [SERVER_THREADS=8] [WRK_THREADS=2] [WRK_NICE=-10] [ENDPOINTS="text embedding nodes"]
#        [SERVE_ARGS="--refresh 100000"]
#        bench/http_bench.sh
# Needs wrk (Debian package `wrk`) and a build with -DMCOO_BUILD_BENCH=ON.
# wrk shares the machine with the server (one event loop per core, which
# also answers unfiltered embedding searches once the index is built, plus
# SERVER_THREADS workers for the rest); WRK_NICE=-10 (root) gives
# the load generator priority when other jobs load the machine.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
build="${BUILD:-build}"
sizes="${SIZES:-10000 100000}"
duration="${DURATION:-60}"
connections="${CONNECTIONS:-64}"
server_threads="${SERVER_THREADS:-8}"
wrk_threads="${WRK_THREADS:-2}"
dir="${DIR:-/tmp/mcoo_http_bench}"
command -v wrk >/dev/null || { echo "http_bench: wrk not found (apt-get install wrk)" >&2; exit 1; }
[[ -x "$build/bench/query_bench" ]] || {
  echo "http_bench: $build/bench/query_bench missing (configure with -DMCOO_BUILD_BENCH=ON)" >&2
  exit 1
}
mkdir -p "$dir"
lua="$dir/embedding.lua"

server_pid=""
cleanup() { [[ -n "$server_pid" ]] && kill "$server_pid" 2>/dev/null || true; }
trap cleanup EXIT

rss_kib() { awk '/^VmRSS/ {print $2}' "/proc/$1/status"; }

# run_wrk NAME URL [LUA]: one wrk run, with RSS sampled every 5 s.
run_wrk() {
  local name="$1" url="$2" script="${3:-}"
  local args=(-t"$wrk_threads" -c"$connections" -d"${duration}s" --timeout 5s --latency)
  [[ -n "$script" ]] && args+=(-s "$script")
  local samples="$dir/rss-$name.txt"
  : > "$samples"
  ( while kill -0 "$server_pid" 2>/dev/null; do rss_kib "$server_pid" >> "$samples"; sleep 5; done ) &
  local sampler=$!
  nice -n "${WRK_NICE:-0}" wrk "${args[@]}" "$url" > "$dir/wrk-$name.txt" 2>&1
  kill "$sampler" 2>/dev/null || true
  wait "$sampler" 2>/dev/null || true
  rss_kib "$server_pid" >> "$samples"
  python3 - "$name" "$dir/wrk-$name.txt" "$samples" <<'PY'
import re, sys
name, path, samples = sys.argv[1:]
text = open(path).read()
def latency(p):
    m = re.search(r"^\s*%s%%\s+([\d.]+)(us|ms|s)\b" % p, text, re.M)
    if not m: return float("nan")
    v, unit = float(m.group(1)), m.group(2)
    return v / 1000 if unit == "us" else v * 1000 if unit == "s" else v
rps = float(re.search(r"Requests/sec:\s+([\d.]+)", text).group(1))
total = int(re.search(r"(\d+) requests in", text).group(1))
non2xx = int(m.group(1)) if (m := re.search(r"Non-2xx or 3xx responses: (\d+)", text)) else 0
sock = re.search(r"Socket errors: connect (\d+), read (\d+), write (\d+), timeout (\d+)", text)
sock_errors = sum(int(x) for x in sock.groups()) if sock else 0
rss = [int(x) for x in open(samples).read().split()] or [0]
print(f"  {name:<22} {rps:9.0f} req/s  p50 {latency(50):7.2f} ms  p99 {latency(99):7.2f} ms  "
      f"requests {total}  errors {non2xx + sock_errors}  "
      f"RSS {rss[0]/1024:.0f} -> {rss[-1]/1024:.0f} MiB (max {max(rss)/1024:.0f})")
PY
}

echo "http_bench: $(nproc) cores, $connections connections, $wrk_threads wrk threads," \
  "$server_threads server threads, ${duration} s per endpoint"
for size in $sizes; do
  "$build/bench/query_bench" --objects "$size" --dim 512 --write-only --dir "$dir" >/dev/null
  map="$dir/map-$size"
  "$build/src/cli/mcoo" serve --map "$map" --port 0 --no-web --no-access-log \
    --threads "$server_threads" ${SERVE_ARGS:-} --json > "$dir/serve.json" 2> "$dir/serve.log" &
  server_pid=$!
  # The start-up document (--json) names the bound port.
  url=$(python3 - "$dir/serve.json" <<'PY'
import json, sys, time
for _ in range(6000):
    try:
        print(json.load(open(sys.argv[1]))["url"]); break
    except (ValueError, KeyError):
        time.sleep(0.1)
else:
    sys.exit("http_bench: mcoo serve did not start")
PY
)
  # One embedding of the map as the query vector; wait for the index build.
  python3 - "$url" "$lua" <<'PY'
import json, sys, time, urllib.request
url, lua = sys.argv[1:]
node = json.load(urllib.request.urlopen(url + "/api/v1/nodes?type=object&limit=1"))["nodes"][0]
vec = json.load(urllib.request.urlopen(f"{url}/api/v1/nodes/{node['id']}?embedding=true"))
vec = vec["node"]["embedding"]
body = json.dumps({"embedding": vec, "k": 10})
t = time.time()
req = urllib.request.Request(url + "/api/v1/search", body.encode(), {"Content-Type": "application/json"})
while True:  # 503 while the server's background index build runs
    try:
        json.load(urllib.request.urlopen(req, timeout=600)); break
    except urllib.error.HTTPError as error:
        if error.code != 503: raise
        time.sleep(1)
open(lua, "w").write('wrk.method = "POST"\nwrk.headers["Content-Type"] = "application/json"\n'
                     'wrk.body = %s\n' % json.dumps(body))
print(f"  first embedding search (index ready) after {time.time() - t:.1f} s")
PY
  echo "$size objects ($(du -sh "$map" | cut -f1) on disk):"
  for endpoint in ${ENDPOINTS:-text embedding nodes}; do
    case "$endpoint" in
      text) run_wrk "search-text-$size" "$url/api/v1/search?q=car&k=10" ;;
      embedding) run_wrk "search-embedding-$size" "$url/api/v1/search" "$lua" ;;
      nodes) run_wrk "nodes-$size" "$url/api/v1/nodes?type=object&limit=100" ;;
    esac
  done
  kill "$server_pid"
  wait "$server_pid" 2>/dev/null || true
  server_pid=""
done
