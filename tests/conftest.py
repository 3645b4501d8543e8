import os

# Tests see the same float64 / cache set-up as users; keep XLA to one thread so
# parallel test processes on small machines do not oversubscribe the cores.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import pytest  # noqa: E402

#: Workers of the whole test run (``addopts = -n auto`` in pyproject.toml). Each JAX-bound test keeps one core busy,
#: so one worker per core, at most two: a third worker on a 2-core machine only adds a collection and compilations.
MAX_WORKERS = 2


@pytest.hookimpl(optionalhook=True)  # a hook of pytest-xdist (the test extra)
def pytest_xdist_auto_num_workers(config):
    """``-n auto``: parallel for the whole suite (``python -m pytest``, ``-m slow``), in-process for targeted runs.

    A run that names its tests (``pytest tests/test_x.py -k y``) is usually a few seconds of work: two workers would
    only add a second collection and a second compilation of every jitted function, and print less readably. An
    explicit ``-n 2`` still parallelizes it; ``PYTEST_XDIST_AUTO_NUM_WORKERS`` overrides the count.
    """
    if "PYTEST_XDIST_AUTO_NUM_WORKERS" in os.environ:
        return int(os.environ["PYTEST_XDIST_AUTO_NUM_WORKERS"])
    if config.args_source is not pytest.Config.ArgsSource.TESTPATHS:
        return 0
    workers = min(MAX_WORKERS, os.cpu_count() or 1)
    return workers if workers > 1 else 0


@pytest.fixture(autouse=True)
def _raster_nesting_unless_the_test_is_about_sparrow(request, monkeypatch):
    """Sparrow's irregular nesting costs one to two seconds per sheet. Tests that are not about nesting get the
    raster packer, which is what ``nesting = "auto"`` falls back to whenever sparrow gives up: the layouts are
    as valid, only less tight. Tests marked ``sparrow`` (the nesting tests, the default run end to end) keep it.
    No test reads or writes the user's nesting cache (:mod:`ctubes.fabrication.nestcache`).
    """
    from ctubes.fabrication import nest, nestcache

    # Each test nests for itself: a layout cached by an earlier run would hide what it checks.
    monkeypatch.setattr(nestcache, "folder", lambda: None)
    if request.node.get_closest_marker("sparrow"):
        return
    monkeypatch.setattr(nest, "sparrow_nest", lambda *args, **kwargs: None)
    monkeypatch.setattr(nest, "available", lambda: False)  # nor are the segments' rows re-checked by nesting
