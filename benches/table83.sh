#!/usr/bin/env bash
# Redoes the thesis's Table 8.3 (ms per frame, sequential and parallel CPU, by particle
# count) with `iisph run`: each scene at the thesis's settings (spacing 0.09 m, dt 3.5 ms)
# scaled to about 4 000 - 175 000 fluid particles. Writes benches/table83.csv.
#   usage: benches/table83.sh [FRAMES]     (default 15 frames per run)
set -euo pipefail
cd "$(dirname "$0")/.."
frames=${1:-15}
cargo build --release -q
bin=target/release/iisph
out=$(mktemp -d)
csv=benches/table83.csv
echo "scene,scale,backend,fluid_particles,boundary_particles,frames,mean_physics_ms,mean_iterations,bytes_per_particle,worst_avg_density_error" > "$csv"
run() { # scene scale
  for backend in seq rayon; do
    "$bin" run "$1" --backend "$backend" --frames "$frames" --set simulation.scale="$2" --out "$out/$1-$2-$backend" 2>/dev/null
    python3 - "$out/$1-$2-$backend/summary.json" "$1" "$2" >> "$csv" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
print(f"{sys.argv[2]},{sys.argv[3]},{s['backend']},{s['fluid_particles']},{s['boundary_particles']},{s['frames']},"
      f"{s['mean_physics_ms']:.2f},{s['mean_iterations']:.2f},{s['bytes_per_particle']:.1f},{s['worst_avg_density_error']:.5f}")
PY
  done
}
for scale in 0.55 0.93 1.30 1.62 1.93; do run breaking_dam $scale; done
for scene in simple two_blocks gallery; do
  for scale in 0.55 0.93 1.30; do run $scene $scale; done
done
cat "$csv"
