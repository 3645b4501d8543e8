import os

# Tests see the same float64 / cache set-up as users; keep XLA to one thread so
# parallel test processes on small machines do not oversubscribe the cores.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import pytest  # noqa: E402


@pytest.fixture(autouse=True)
def _raster_nesting_unless_the_test_is_about_sparrow(request, monkeypatch):
    """Sparrow's irregular nesting costs one to two seconds per sheet. Tests that are not about nesting get the
    raster packer, which is what ``nesting = "auto"`` falls back to whenever sparrow gives up: the layouts are
    as valid, only less tight. Tests marked ``sparrow`` (the nesting tests, the default run end to end) keep it.
    """
    if request.node.get_closest_marker("sparrow"):
        return
    from ctubes.fabrication import nest

    monkeypatch.setattr(nest, "sparrow_nest", lambda *args, **kwargs: None)
