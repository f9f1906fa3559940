#!/usr/bin/env bash
# Soak (not part of CI): the demo for 10 minutes (or $1 seconds) at 1 kHz on the simulator, the
# stylus on its built-in looped motion (`--stylus device`: the task never completes, so it runs on),
# reporting panics, memory growth per process and haptic deadline misses. Writes the summary to
# soak-summary.json and the processes' logs to soak.log in the current directory.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-600}
cargo build --release --workspace
./target/release/teleopd demo --stylus device --seconds "$secs" --summary-json soak-summary.json 2> soak.log || true
panics=$(grep -c "panicked" soak.log || true)
/usr/bin/python3 - "$panics" <<'PY'
import json, sys
s = json.load(open("soak-summary.json"))
h = s["haptic_loop"]
print(f"soak: {s['seconds']:.0f} s, clean shutdown {s['clean_shutdown']}, panics {sys.argv[1]}")
print(f"  haptic loop: {h['ticks']} ticks ({h['ticks'] / s['seconds']:.1f}/s), overruns {h['overruns']}, "
      f"period p50 {h['period_us']['p50']:.1f} us p99 {h['period_us']['p99']:.1f} us max {h['period_us']['max']:.1f} us")
for name, p in s["processes"].items():
    print(f"  {name:14} exit {p['exit']}, peak RSS {p['rss_peak_kib']} KiB, RSS growth after warm-up {p['rss_growth_kib']} KiB")
for k, v in s["services"].items():
    print(f"  {k:15} published {v['published']} received {v['received']} rejected {v['rejected']}")
PY
