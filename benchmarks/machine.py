"""The machine a benchmark ran on, for the line each script prints with its figures."""

from __future__ import annotations

import platform
import subprocess


def cpu_name() -> str:
    """The CPU's model name: /proc/cpuinfo's, else lscpu's, else what platform says."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"
