"""The machine a benchmark ran on, as `dpl` records it (results.json's `machine`): the CPU
model, its thread count and the SIMD features its kernels choose between. Shared by the
side-by-side benchmark scripts beside this file."""

import os
import platform

SIMD = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512bw", "avx512vl", "avx512_vnni",
        "avx512_bf16", "avx512_fp16")


def machine():
    """{"cpu", "threads", "simd"} read from /proc/cpuinfo (the platform's name elsewhere)."""
    model, flags = platform.machine(), set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name":
                    model = value.strip()
                elif key.strip() == "flags":
                    flags = set(value.split())
    except OSError:
        pass
    return {"cpu": model, "threads": os.cpu_count(), "simd": [f for f in SIMD if f in flags]}
