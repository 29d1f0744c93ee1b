import jax
import pytest
from hypothesis import settings


jax.config.update("jax_enable_x64", True)

# Each example is a solve; the compiled function is shared, so examples are cheap, but
# keep the count modest for CI on two cores.
settings.register_profile("ci", max_examples=25, deadline=None, derandomize=True)
settings.load_profile("ci")


@pytest.fixture(autouse=True)
def _x64_stays_on():
    yield
    jax.config.update("jax_enable_x64", True)
