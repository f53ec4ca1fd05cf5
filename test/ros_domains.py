"""ROS domain ids for tests: each pytest-xdist worker owns a disjoint block, so concurrent tests never share one."""

from __future__ import annotations

import os
import random

MAX_DOMAIN = 101  # on Linux, ids above 101 map DDS ports into the ephemeral range (ROS 2 docs)


def worker_count() -> int:
    """pytest-xdist's number of workers (1 without xdist)."""
    return max(int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1), 1)


def worker_domains() -> range:
    """This process's ROS domain ids: 1-101 split into one block per pytest-xdist worker (all of them
    without xdist). The block's first id is the worker's default ``ROS_DOMAIN_ID`` (conftest.py) for
    processes started without one; :func:`random_domain` draws from the rest."""
    wid = os.environ.get("PYTEST_XDIST_WORKER", "")
    count = worker_count()
    index = int(wid[2:]) if wid.startswith("gw") and wid[2:].isdigit() else 0
    size = MAX_DOMAIN // count
    return range(1 + index * size, 1 + (index + 1) * size)


def random_domain() -> int:
    block = worker_domains()
    return random.choice(block[1:] if len(block) > 1 else block)
