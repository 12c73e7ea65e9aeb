"""Which Ray a vertinav program runs on: one ``address`` rule for the sweep, the Ray collectors and the evaluation.

A plain ``ray.init()`` joins the cluster whose address the last ``ray start`` on this machine wrote
into ``/tmp/ray/ray_current_cluster``: someone else's cluster, if another user or program started
one. vertinav never calls it so. :func:`ray_init_args` turns a configured address into the
arguments of ``ray.init``:

- ``None`` (the default of every address key): the cluster named by ``RAY_ADDRESS`` when that is
  set, otherwise a new Ray of this process's own (``address="local"``), even where a ``ray start``
  cluster runs on the machine;
- ``"local"``: a new Ray of its own, whatever ``RAY_ADDRESS`` says;
- ``"auto"``: the ``ray start`` cluster of this machine (Ray's own lookup);
- ``HOST:PORT`` (the head's GCS port, ``ray start --head --port=PORT``) or ``ray://HOST:PORT``
  (Ray Client): that cluster.

The keys: ``address`` of ``recipes/config/sweep.yaml`` and ``collector.address`` of the training
recipes (docs/scale-out.md, "On a Ray cluster").
"""

from __future__ import annotations

import os
import re

from vertinav.checks import Check

ADDRESS_ENV = "RAY_ADDRESS"
# host: a name or an IPv4 address (letters, digits, '.', '-', '_'), or [IPv6]; port: 1-65535
_HOST_PORT = re.compile(r"(ray://)?([A-Za-z0-9._-]+|\[[0-9A-Fa-f:.]+\]):([0-9]{1,5})")


def is_address(value) -> bool:
    """``'local'``, ``'auto'``, ``HOST:PORT`` or ``ray://HOST:PORT`` (not ``None``: wrap in ``optional``)."""
    if not isinstance(value, str):
        return False
    if value in ("local", "auto"):
        return True
    m = _HOST_PORT.fullmatch(value)
    return m is not None and 1 <= int(m.group(3)) <= 65535


ADDRESS = Check(is_address, "'local', 'auto', HOST:PORT or ray://HOST:PORT (a Ray cluster's head)")


def check_address(value, key: str = "address"):
    """``value`` if it is ``None`` or an address; a ValueError naming ``key`` and the rule otherwise."""
    if value is None or ADDRESS(value):
        return value
    raise ValueError(f"{key}={value!r}: must be null (a Ray of its own on this machine, or the cluster of "
                     f"{ADDRESS_ENV}) or {ADDRESS.rule}")


def ray_init_args(address: str | None = None, key: str = "address", **local) -> dict:
    """The ``ray.init`` arguments that join ``address`` (module docstring); ``local`` only for a Ray of its own.

    ``local``: arguments of a new local Ray (``num_cpus=2``, ``include_dashboard=False``); they are
    left out when joining a cluster, whose nodes have their resources already.
    """
    check_address(address, key)
    if address is None:
        address = os.environ.get(ADDRESS_ENV) or "local"
    if address == "local":
        return {"address": "local", **local}
    return {"address": address}
