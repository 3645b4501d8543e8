import os

# Tests see the same float64 / cache set-up as users; keep XLA to one thread so
# parallel test processes on small machines do not oversubscribe the cores.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import pytest  # noqa: E402

#: Workers of the whole test run: two per core, at most four. Many tests wait more than they compute (a browser
#: drawing in software, a child process, a server's reply), so a worker per core leaves the cores idle: on the
#: 2-core machine the default run took 302 s on 2 workers, 179 s on 4 and 184 s on 6 (1.6 cores busy). More
#: workers mostly add collections (about 5 s of CPU each) and compilations of the same functions.
MAX_WORKERS = 4
WORKERS_PER_CORE = 2


@pytest.hookimpl(tryfirst=True)
def pytest_cmdline_main(config):
    """With pytest-xdist installed and no ``-n`` given: ``-n auto --dist worksteal``.

    Here rather than in ``addopts`` so that ``-p no:xdist`` and an install without the test extra still run.
    worksteal hands each worker a contiguous half of the tests (a module's fixtures and compilations stay on one
    worker) and lets an idle worker take the end of the other's queue.
    """
    # A worker runs this hook too (xdist calls pytest_cmdline_main in it after clearing -n): giving it workers of
    # its own would make every worker start two more, recursively, until the machine runs out of processes.
    if hasattr(config, "workerinput") or not config.pluginmanager.hasplugin("xdist") or config.option.collectonly:
        return
    if config.option.numprocesses is None:
        config.option.numprocesses = "auto"
    if config.option.dist == "no" and config.option.numprocesses != 0:
        config.option.dist = "worksteal"


@pytest.hookimpl(optionalhook=True)  # a hook of pytest-xdist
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
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    workers = min(MAX_WORKERS, WORKERS_PER_CORE * cores)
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
