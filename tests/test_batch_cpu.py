"""acs_jax.batch.cpu: the XLA flags CPU batch runs add (and never add twice or too late)."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings

import jax.numpy as jnp

from acs_jax.batch import cpu


def test_flags_respect_what_the_user_set(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true --xla_force_host_platform_device_count=3")
    assert cpu.cpu_batch_flags(2) == []
    monkeypatch.setenv("XLA_FLAGS", "")
    flags = cpu.cpu_batch_flags(4)
    assert "--xla_force_host_platform_device_count=4" in flags
    assert cpu.cpu_batch_flags(1) == [f for f in flags if "device_count" not in f]


def test_too_late_changes_nothing(monkeypatch):
    jnp.zeros(1).block_until_ready()  # the backend is running in this process
    monkeypatch.setenv("XLA_FLAGS", "")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        assert cpu.apply_cpu_batch_flags(2) == []
    assert os.environ["XLA_FLAGS"] == ""
    assert any("already running" in str(x.message) for x in w)


def test_applied_before_start_gives_n_cpu_devices():
    code = ("from acs_jax.batch.cpu import apply_cpu_batch_flags; added = apply_cpu_batch_flags(3); "
            "import jax; print(jax.device_count('cpu'), len(added))")
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS="")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    n_dev, n_added = map(int, out.stdout.split())
    assert n_dev == 3 and n_added >= 1
