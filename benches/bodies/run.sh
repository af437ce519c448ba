#!/usr/bin/env bash
# Bodies' convergence on the GPU host (see BENCHMARKS.md "Rigid bodies"): the buoyancy of a
# still sphere at three spacings, and a floating box's draft at three. After
# scripts/gpu-host/pack: run({command: "bash benches/bodies/run.sh", carry: [".gl", ".gpu-bin"]}).
set -u
for f in .gl/*.deb; do dpkg -x "$f" /; done
ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json XDG_RUNTIME_DIR=/tmp
B=.gpu-bin/iisph
D=benches/bodies
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
for s in 0.02 0.0125 0.01; do
  timeout 150 $B run $D/sphere_3d.toml --backend gpu --set simulation.spacing=$s --out /tmp/sphere_$s --overwrite 2>&1 | tail -1
  # The mean upward force (pressure_y + friction_y) over the last second.
  awk -F, -v s=$s 'NR > 1 && $1 > 1.0 { f += $3 + $6; n++ } END { printf "sphere spacing %s: %.2f N up (buoyancy 41.09), %+.2f %%, %d samples\n", s, f / n, 100 * (f / n / 41.09 - 1), n }' /tmp/sphere_$s/probes.csv
done
for s in 0.01 0.005 0.0025; do
  timeout 200 $B run $D/float_2d.toml --backend gpu --set simulation.spacing=$s --out /tmp/float_$s --overwrite 2>&1 | tail -1
  # The draft: mean level (probes) less the mean bottom (centre - 0.05) over 2-6 s.
  paste -d, /tmp/float_$s/probes.csv /tmp/float_$s/bodies.csv | awk -F, -v s=$s 'NR > 1 && $1 >= 2.0 { l += ($2 + $3) / 2; b += $6 - 0.05; n++ } END { printf "float spacing %s: level %.4f, bottom %.4f, draft %.4f m (0.05), %+.2f %%\n", s, l / n, b / n, l / n - b / n, 100 * ((l / n - b / n) / 0.05 - 1) }'
done
