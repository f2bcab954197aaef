"""Shared fixtures: small worlds built once per session, and the tiny reference searches built once per test run;
the tiers: tests marked `slow` (minutes each, end to end) run only with AUTORL_NAV_SLOW=1 or a -m expression that
names `slow`; the slowest test modules are collected first, so that pytest-xdist's workers (pyproject: -n 2, one
module at a time) finish together."""

import os
import tempfile

import pytest

from tests.xla_level import compile_fast

os.environ.setdefault("AUTORL_NAV_CACHE", os.path.join(tempfile.gettempdir(), "autorl_nav_test_cache"))
# Most tests compile more than they run: the CPU backend at LLVM -O0 takes the DDPG tests from 125 s to 71 s
# (measured on a 2-core AMD EPYC, 2026-12-17). Set before JAX starts; subprocesses inherit it. Tests compare
# runs made under the same flag; no test compares with figures measured at -O2 except where it says so.
compile_fast()

from autorl_nav.train.devices import use_cpu_cores  # noqa: E402

use_cpu_cores(2)  # before any JAX computation: every even population trains split over two CPU devices

from autorl_nav.env.world_cache import get_world  # noqa: E402
from autorl_nav.sim.grid import WorldConfig  # noqa: E402
from autorl_nav.sim.procedural import empty_room, generate_office  # noqa: E402
from tests.search_runs import shared_search  # noqa: E402

ROOM_CFG = WorldConfig(path_min_m=5.0, path_max_m=10.0, n_paths=16)
SLOW = os.environ.get("AUTORL_NAV_SLOW") == "1"  # both tiers (.ci/run sets it)
REQUIRE_SERVICES = os.environ.get("AUTORL_NAV_REQUIRE_SERVICES") == "1"  # CI: PostgreSQL and ROS must be tested
# Minutes of a 2-worker run, both tiers (AUTORL_NAV_SLOW=1) / the default tier: the quick preset about 13 / 0, the
# resume tests 11 / 1, the search tests 9 / 5, the learning test 5 / 0, the benchmarks' smoke runs 6.5 / 0, DDPG 4 / 4
SLOWEST_FIRST = ("test_search_quick.py", "test_search_resume.py", "test_search.py", "test_learning.py",
                 "test_bench_smoke.py", "test_ddpg.py")


def pytest_configure(config):
    """CI asks for the services' tests (AUTORL_NAV_REQUIRE_SERVICES=1): they are slow, so the slow tier must run."""
    if REQUIRE_SERVICES and not SLOW:
        raise pytest.UsageError("AUTORL_NAV_REQUIRE_SERVICES=1 needs AUTORL_NAV_SLOW=1: the PostgreSQL, Ray and ROS "
                                "tests are in the slow tier")


def pytest_collection_modifyitems(config, items):
    """Skip the slow tier unless asked for; run the slowest modules first (a stable sort keeps every module's own
    order)."""
    if not SLOW and "slow" not in (config.getoption("markexpr") or ""):
        skip = pytest.mark.skip(reason="slow tier: AUTORL_NAV_SLOW=1 python -m pytest runs it")
        for item in items:
            if item.get_closest_marker("slow"):
                item.add_marker(skip)
    rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


@pytest.fixture(scope="session")
def room_map():
    """A closed 12 x 12 m empty room."""
    return empty_room(12.0, 12.0)


@pytest.fixture(scope="session")
def room_world(room_map):
    """World of the empty room."""
    return get_world(room_map, ROOM_CFG)


@pytest.fixture(scope="session")
def office_world():
    """World of a small procedural office."""
    return get_world(generate_office(24.0, 16.0, seed=3), WorldConfig(n_paths=16))


@pytest.fixture(scope="session")
def reference(tmp_path_factory, worker_id):  # worker_id: pytest-xdist's fixture ('gw0', ..., or 'master')
    """(out dir, summary) of one uninterrupted tiny search."""
    return shared_search(tmp_path_factory, worker_id, "reference")


@pytest.fixture(scope="session")
def halving_reference(tmp_path_factory, worker_id):
    """(out dir, summary) of one uninterrupted tiny search with successive halving."""
    return shared_search(tmp_path_factory, worker_id, "halving", "--halving")
