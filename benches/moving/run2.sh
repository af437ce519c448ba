#!/usr/bin/env bash
# After the moving keys became a searched list (no table): the tests, moving against still.
set -u
for f in .gl/*.deb; do dpkg -x "$f" /; done
ldconfig
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json XDG_RUNTIME_DIR=/tmp
B=.gpu-bin
IISPH_REQUIRE_GPU=1 timeout 200 $B/gpu --test-threads 1 moving 2>&1 | grep -E '^test |result|panicked'
for i in 1 2 3; do
  for s in still paddle; do
    for sc in 1 3.43; do echo "$s scale $sc: $(timeout 60 $B/step_bench benches/moving/$s.toml 30 simulation.scale=$sc 2>/dev/null | tail -1 | cut -d, -f1-7)"; done
  done
done
