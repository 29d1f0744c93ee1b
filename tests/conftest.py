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


@pytest.fixture(autouse=True, scope="session")
def _no_user_corrections(tmp_path_factory):
    # default_corrections() prefers $ESCAPE_JAX_CORRECTIONS and the user data file (made
    # by `escape-jax fit --write-default`); the tests check the shipped coefficients.
    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("ESCAPE_JAX_CORRECTIONS", raising=False)
        mp.setenv("XDG_DATA_HOME", str(tmp_path_factory.mktemp("user-data")))
        yield
