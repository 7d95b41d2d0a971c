"""acs_jax: differentiable attitude estimation for low-cost MEMS IMUs on legged robots."""

__version__ = "0.1.0"

from acs_jax.recording import Recording, RecordingError  # noqa: E402

__all__ = ["Recording", "RecordingError", "estimate", "Estimate", "__version__"]


def __getattr__(name):
    # acs_jax.estimate / acs_jax.Estimate (acs_jax.api) load on first use: `import acs_jax` stays light
    if name in ("estimate", "Estimate"):
        from acs_jax import api

        return getattr(api, name)
    raise AttributeError(f"module 'acs_jax' has no attribute {name!r}")
