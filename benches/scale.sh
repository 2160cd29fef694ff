#!/usr/bin/env bash
# Scale runs of `puzzle run`: N agent processes on this host over iceoryx2, on generated meshes
# with seeded random starts. One line per run:
#   N, clock, rate, formed, sim s, ticks, wall s, startup s (the world waiting for every process),
#   ticks per second after startup, missed fraction, overruns,
#   latency p50/p99 µs, resident MiB per agent (mean, max), coordinator and world MiB,
#   CPU s per agent per wall second.
#
# usage: benches/scale.sh [N | FILE.toml …]  (default: 16 64 256; N: an R × C mesh, R the largest
#                                             divisor ≤ √N; FILE: that scenario, e.g. one written by
#                                             `puzzle experiment formation --scenarios-only`, with
#                                             its time limit and control rate set per run)
# env:   PUZZLE=path/to/puzzle              (default: target/release/puzzle, built if missing)
#        LOCKSTEP_LIMIT=seconds simulated    (lock-step runs; default: 60 per robot → formation)
#        REALTIME_LIMIT=seconds              (real-time runs; default 20)
#        RATES="100 30"                      (real-time rates to run; empty: none)
set -euo pipefail
cd "$(dirname "$0")/.."

sizes=("$@")
[ ${#sizes[@]} -eq 0 ] && sizes=(16 64 256)
if [ -z "${PUZZLE:-}" ]; then
  cargo build --release --quiet
  PUZZLE="${CARGO_TARGET_DIR:-target}/release/puzzle"
fi
rates="${RATES-100 30}"
realtime_limit="${REALTIME_LIMIT:-20}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

# Samples the resident memory and CPU time of the run's children (world, coordinator, agents)
# once a second until the run ends, as "pid rss_kib cpu_s role" lines.
sample() {
  local run_pid=$1 out=$2
  : >"$out"
  local tck
  tck=$(getconf CLK_TCK)
  while kill -0 "$run_pid" 2>/dev/null; do
    # pid, RSS KiB, CPU seconds (user + system, from /proc), role.
    for pid in $(ps -o pid= --ppid "$run_pid" 2>/dev/null); do
      [ -r "/proc/$pid/stat" ] || continue
      rss=$(awk '/^VmRSS:/ { print $2 }' "/proc/$pid/status" 2>/dev/null || echo 0)
      cpu=$(awk -v t="$tck" '{ sub(/^.*\) /, ""); printf "%.2f", ($12 + $13) / t }' "/proc/$pid/stat" 2>/dev/null || echo 0)
      role=$(tr '\0' ' ' 2>/dev/null <"/proc/$pid/cmdline" | awk '{ print $2 }')
      echo "$pid ${rss:-0} ${cpu:-0} $role" >>"$out"
    done
    sleep 1
  done
}

summarise_ps() {
  # pid rss cpu role: max rss and last cpu per pid, then per role.
  awk '{
      pid = $1; rss[pid] = ($2 > rss[pid] ? $2 : rss[pid]); cpu[pid] = $3; role[pid] = $4
    }
    END {
      for (p in role) {
        r = role[p]
        if (r == "agent") { n++; sum += rss[p]; if (rss[p] > max) max = rss[p]; cpus += cpu[p] }
        else if (r == "coordinator") c = rss[p]
        else if (r == "world") w = rss[p]
      }
      printf "%.1f %.1f %.1f %.1f %.2f %d", (n ? sum / n / 1024 : 0), max / 1024, c / 1024, w / 1024, (n ? cpus / n : 0), n
    }' "$1"
}

# The scenario of one run, at `rate` Hz with `limit` simulated seconds: a generated mesh of N
# robots, or a copy of FILE with its [world] time limit and control rate replaced.
scenario_of() {
  local what=$1 rate=$2 limit=$3 out=$4
  if [[ "$what" == *.toml ]]; then
    awk -v rate="$rate" -v limit="$limit" '
      /^\[/ { world = ($0 == "[world]") }
      world && /^time_limit_s *=/ { print "time_limit_s = " limit; next }
      world && /^control_rate_hz *=/ { print "control_rate_hz = " rate; next }
      { print }' "$what" >"$out"
  else
    # rows × cols = N with rows the largest divisor of N up to √N (16: 4 × 4, 128: 8 × 16).
    local rows cols
    rows=$(awk -v n="$what" 'BEGIN { r = int(sqrt(n) + 1e-9); while (n % r) r--; print r }')
    cols=$((what / rows))
    "$PUZZLE" generate --rows "$rows" --cols "$cols" --seed 1 --rate "$rate" --time-limit "$limit" >"$out"
  fi
}

run_one() {
  local what=$1 clock=$2 rate=$3 limit=$4
  local scenario="$work/run-$rate.toml"
  scenario_of "$what" "$rate" "$limit" "$scenario"
  local n label
  n=$(grep -c '^\[\[robot\]\]' "$scenario")
  label=$n
  [[ "$what" == *.toml ]] && label="$n ($(basename "$what" .toml))"
  local flags=(--json --no-plot --swarm "scale$n$clock$rate")
  [ "$clock" = lockstep ] && flags+=(--lockstep)
  local start end
  start=$(date +%s.%N)
  "$PUZZLE" run "$scenario" "${flags[@]}" >"$work/out.json" 2>"$work/err.txt" &
  local pid=$!
  sample "$pid" "$work/ps.txt" &
  local sampler=$!
  local status=0
  wait "$pid" || status=$?
  end=$(date +%s.%N)
  wait "$sampler" || true
  local wall
  wall=$(awk -v a="$start" -v b="$end" 'BEGIN { printf "%.1f", b - a }')
  local mem
  mem=$(summarise_ps "$work/ps.txt")
  python3 - "$work/out.json" "$n" "$clock" "$rate" "$wall" "$status" "$label" $mem <<'EOF'
import json, sys
path, n, clock, rate, wall, status, label = sys.argv[1:8]
agent_mean, agent_max, coord, world, cpu, agents = sys.argv[8:14]
try:
    v = json.load(open(path))
except Exception:
    print(f"| {label} | {clock} | {rate} | run failed (exit {status}) | | | | | | | | | | | | |")
    sys.exit(0)
n, wall = int(n), float(wall)
ticks = v["ticks"]
missed = v["missed_commands"] / max(1, ticks * n)
lat = v["latency_us"]
cpu_per_wall = float(cpu) / wall if wall > 0 else 0.0
print(f"| {label} | {clock} | {rate} | {'yes' if v['formed'] else 'no'} ({v['pairs_formed']}/{v['pairs_goal']}) "
      f"| {v['sim_time_s']:.1f} | {ticks} | {wall:.1f} | {v['startup_s']:.1f} | {ticks / max(1e-9, wall - v['startup_s']):.0f} | {100 * missed:.2f} % "
      f"| {v['overruns']} | {lat['p50']} / {lat['p99']} | {agent_mean} / {agent_max} | {coord} | {world} "
      f"| {cpu_per_wall:.3f} |")
EOF
}

echo "| N | clock | rate Hz | formed (pairs) | sim s | ticks | wall s | startup s | ticks/s after startup | missed | overruns | latency p50 / p99 µs | agent MiB mean / max | coordinator MiB | world MiB | CPU s per agent per wall s |"
echo "| ---: | --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | --- | ---: | ---: | ---: |"
for what in "${sizes[@]}"; do
  if [[ "$what" == *.toml ]]; then
    [ -r "$what" ] || { echo "benches/scale.sh: $what: no such scenario file" >&2; exit 2; }
    n=$(grep -c '^\[\[robot\]\]' "$what")
  else
    [[ "$what" =~ ^[1-9][0-9]*$ ]] || { echo "benches/scale.sh: $what: not a number of robots nor a .toml file" >&2; exit 2; }
    n=$what
  fi
  run_one "$what" lockstep 100 "${LOCKSTEP_LIMIT:-$((60 * n))}"
  for rate in $rates; do
    run_one "$what" realtime "$rate" "$realtime_limit"
  done
done
