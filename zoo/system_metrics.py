"""This machine's CPU, memory and GPU use while a run trains, under MLflow's system-metric names, so the MLflow
UI's "System metrics" tab shows them. Sampled by the training loop and logged like any metric: a sweep trial's
reach the store through the driver, which stays the store's one writer."""
from __future__ import annotations

import time

import psutil
import torch


class SystemSampler:
    """At most one sample every `every` seconds (0: never)."""

    def __init__(self, every: float):
        self.every, self.last = float(every), float("-inf")
        self.process = psutil.Process()
        psutil.cpu_percent(None)  # the first reading is since this call

    def sample(self) -> dict[str, float]:
        now = time.monotonic()
        if not self.every or now - self.last < self.every:
            return {}
        self.last = now
        memory = psutil.virtual_memory()
        values = {"system/cpu_utilization_percentage": psutil.cpu_percent(None),
                  "system/system_memory_usage_megabytes": memory.used / 2**20,
                  "system/system_memory_usage_percentage": memory.percent,
                  "system/process_memory_rss_megabytes": self.process.memory_info().rss / 2**20}
        if torch.cuda.is_available():
            for i in range(torch.cuda.device_count()):
                free, total = torch.cuda.mem_get_info(i)
                values[f"system/gpu_{i}_memory_usage_megabytes"] = (total - free) / 2**20
                values[f"system/gpu_{i}_memory_usage_percentage"] = 100 * (total - free) / total
        return values
