#!/usr/bin/env bash
# Moving obstacles on the GPU host (BENCHMARKS.md): the tests, a still scene's step before
# and after the change (step_bench_old: the build before it), moving against still.
set -u
for f in .gl/*.deb; do dpkg -x "$f" /; done
ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json XDG_RUNTIME_DIR=/tmp
B=.gpu-bin
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader
IISPH_REQUIRE_GPU=1 timeout 200 $B/gpu --test-threads 1 2>&1 | grep -E '^test |result|panicked|piston_tank|densest'
for i in 1 2; do
  for b in step_bench_old step_bench; do
    for sc in 1 3.43; do echo "static $b scale $sc: $(timeout 60 $B/$b breaking_dam 30 simulation.scale=$sc 2>/dev/null | tail -1)"; done
  done
  for s in still paddle; do
    for sc in 1 3.43; do echo "$s scale $sc: $(timeout 60 $B/step_bench benches/moving/$s.toml 30 simulation.scale=$sc 2>/dev/null | tail -1)"; done
  done
done
for s in wave_flume_2d benches/moving/flume_still.toml; do
  timeout 60 $B/iisph run $s --backend gpu --until 2 --out "$OUT/$(basename $s .toml)" 2>&1 | tail -1
done
