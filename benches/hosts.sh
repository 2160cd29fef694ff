#!/usr/bin/env bash
# One swarm across three network hosts, as tests/hosts.rs makes them (network namespaces on a
# veth switch, each with its own tmpfs on /dev/shm): the world, the coordinator, agents 1 and 2
# and a bridge on the base host (10.77.0.1), agent 3 and a bridge on a companion (10.77.0.2),
# agent 4 alone over zenoh on another (10.77.0.3). Forms mesh4 in real time (or with
# LOCKSTEP=1 in lock-step) and prints, from that one run, the world's pose → command latency per
# robot and each bridge's statistics (messages each way, µs each, CPU).
#
# usage: sudo benches/hosts.sh             (needs root: namespaces and mounts)
# env:   PUZZLE=path/to/puzzle              (default: target/release/puzzle, built if missing)
#        LOCKSTEP=1                          (lock-step instead of real time)
#        TLS=1                               (zenoh over TLS between the hosts, with the
#                                             certificates `puzzle certs` makes for them)
set -euo pipefail
cd "$(dirname "$0")/.."

if [ -z "${PUZZLE:-}" ]; then
  cargo build --release --quiet
  PUZZLE="${CARGO_TARGET_DIR:-target}/release/puzzle"
fi
tag="pzb$$"
swarm="bench-$tag"
work="$(mktemp -d)"
holders=()
pids=()

teardown() {
  for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  for p in "${holders[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  for h in 0 1 2; do ip netns del "${tag}h$h" 2>/dev/null || true; done
  ip netns del "${tag}s" 2>/dev/null || true
  rm -rf "$work"
}
trap teardown EXIT

ip netns add "${tag}s"
ip -n "${tag}s" link add br0 type bridge
ip -n "${tag}s" link set br0 up
for h in 0 1 2; do
  ns="${tag}h$h"
  ip netns add "$ns"
  ip link add "$ns" netns "$ns" type veth peer name "${ns}p" netns "${tag}s"
  ip -n "${tag}s" link set "${ns}p" master br0 up
  ip -n "$ns" addr add "10.77.0.$((h + 1))/24" dev "$ns"
  ip -n "$ns" link set "$ns" up
  ip -n "$ns" link set lo up
  # The host's holder: a mount namespace with its own /dev/shm; it writes its pid when ready.
  ip netns exec "$ns" unshare --mount --propagation private sh -c \
    "mount -t tmpfs -o size=512m,mode=1777 tmpfs /dev/shm && echo \$\$ > $work/holder$h && exec sleep 3600" &
  holders+=($!)
done
for h in 0 1 2; do
  for _ in $(seq 100); do [ -s "$work/holder$h" ] && break; sleep 0.05; done
done

# on HOST NAME ARGS…: starts `puzzle ARGS…` on host HOST, its output in $work/NAME.{out,err}.
on() {
  local h=$1 name=$2
  shift 2
  nsenter -t "$(cat "$work/holder$h")" -m -n -- "$PUZZLE" "$@" --swarm "$swarm" \
    >"$work/$name.out" 2>"$work/$name.err" &
  pids+=($!)
  eval "pid_$name=$!"
}

scenario="$PWD/scenarios/mesh4.toml"
clock=()
[ "${LOCKSTEP:-0}" = 1 ] && clock=(--lockstep)
# Only what crosses hosts speaks zenoh (the bridges, agent 4): only they hold certificates.
scheme=tcp
tls=()
if [ "${TLS:-0}" = 1 ]; then
  scheme=tls
  "$PUZZLE" certs --out "$work/certs" --robots 1-4 --host base=world,coordinator,1,2 \
    --host companion-1=3 >/dev/null
  tls=(--tls "$work/certs")
fi
on 0 bridge0 bridge --listen "$scheme/10.77.0.1:7447" --json "${tls[@]}" \
  ${tls[0]:+--host-name base}
on 1 bridge1 bridge --listen "$scheme/10.77.0.2:7447" --connect "$scheme/10.77.0.1:7447" --json \
  "${tls[@]}" ${tls[0]:+--host-name companion-1}
on 0 world world "$scenario" --json "${clock[@]}"
on 0 coordinator coordinator "$scenario"
on 0 agent1 agent "$scenario" --id 1
on 0 agent2 agent "$scenario" --id 2
on 1 agent3 agent "$scenario" --id 3
on 2 agent4 agent "$scenario" --id 4 --transport zenoh --listen "$scheme/10.77.0.3:7447" \
  --connect "$scheme/10.77.0.1:7447" "${tls[@]}"
# shellcheck disable=SC2154 # set by `on`
wait "$pid_world" || true
sleep 1
# shellcheck disable=SC2154
kill -TERM "$pid_bridge0" "$pid_bridge1"
# shellcheck disable=SC2154
wait "$pid_bridge0" "$pid_bridge1" || true

if [ ! -s "$work/world.out" ]; then
  echo "the world reported nothing; its log:" >&2
  cat "$work/world.err" >&2
  exit 1
fi
python3 - "$work" <<'EOF'
import json, sys
work = sys.argv[1]
w = json.load(open(f"{work}/world.out"))
print(f"clock {w['clock']}, formed {w['summary']['formed']}, missed {w['missed_commands']}, "
      f"sim {w['summary']['sim_time_s']} s")
where = {"1": "base host", "2": "base host", "3": "companion, bridged", "4": "companion, zenoh"}
for rid, l in w["latency_by_robot_us"].items():
    print(f"robot {rid} ({where.get(rid, '?')}): pose → command p50 {l['p50']} µs, "
          f"p99 {l['p99']} µs, max {l['max']} µs, {l['samples']} samples")
for b in ("bridge0", "bridge1"):
    s = json.load(open(f"{work}/{b}.out"))
    n = s["to_zenoh"] + s["to_ice"]
    cpu = s["cpu_ms"] * 1000 / n if n else 0
    print(f"{b}: to zenoh {s['to_zenoh']} ({s['to_zenoh_mean_us']:.1f} µs each), "
          f"to iceoryx2 {s['to_ice']} ({s['to_ice_mean_us']:.1f} µs each), echoes {s['echoes']}, "
          f"discovery {s['discoveries']} × {s['discovery_mean_us']:.0f} µs, "
          f"CPU {s['cpu_ms']:.0f} ms = {cpu:.0f} µs per message")
EOF
