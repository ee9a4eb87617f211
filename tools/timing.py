"""Timing helpers shared by the PyTorch reference scripts (`torch_fcos_step.py`,
`torch_policy_step.py`); run by hand, never by CI."""

import platform
import time


def time_calls(fn, warmup, n):
    """Seconds of each of `n` calls of `fn`, after `warmup` untimed ones."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def cpu_name():
    """The CPU's model name, as Linux reports it."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"
