import jax
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
# Implicit broadcasting between arrays of different rank hides shape bugs: refuse it.
jax.config.update("jax_numpy_rank_promotion", "raise")


def pytest_collection_modifyitems(config, items):
    # Fail loudly rather than run in float32 if something switched x64 off.
    assert jax.config.jax_enable_x64


@pytest.fixture(autouse=True)
def _x64():
    assert jax.config.jax_enable_x64
    yield
