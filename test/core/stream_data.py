"""Synthetic joint streams for the stream-session tests: rest, an exponential convergence (eq. 1), rest."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NS = 1_000_000_000


@dataclass
class Stream:
    stamps_ns: np.ndarray  # (T,) int64
    names: list[str]
    positions: np.ndarray  # (T, n)
    onset_index: int  # index of the last rest sample before the motion

    def arrivals(self, latency_s: float = 0.002) -> np.ndarray:
        """Arrival times [s]: the stamps plus a constant latency (a healthy stream)."""
        return self.stamps_ns * 1e-9 + latency_s


def motion_stream(seed: int = 0, n_joints: int = 8, rate_hz: float = 200.0, rest_before_s: float = 0.5,
                  motion_s: float = 1.5, rest_after_s: float = 1.0, t0_s: float = 100.0) -> Stream:
    """Rest, then every joint converging exponentially (gains 2-5 /s, amplitudes 0.1-0.5 rad), then rest."""
    rng = np.random.default_rng(seed)
    gains = rng.uniform(2.0, 5.0, n_joints)
    amplitudes = rng.uniform(0.1, 0.5, n_joints) * rng.choice([-1.0, 1.0], n_joints)
    period_ns = int(round(NS / rate_hz))
    count = int(round((rest_before_s + motion_s + rest_after_s) * rate_hz))
    k = np.arange(count)
    stamps = int(round(t0_s * NS)) + k * period_ns
    onset = int(round(rest_before_s * rate_hz))
    tau = np.clip((k - onset) / rate_hz, 0.0, motion_s)[:, None]
    positions = 0.2 + amplitudes * (1.0 - np.exp(-gains * tau))
    return Stream(stamps.astype(np.int64), [f"joint_{j}" for j in range(n_joints)], positions, onset)
