"""Collection overlapped with learning: TorchRL's synchronous Ray collector, one batch ahead.

TorchRL's ``RayCollector`` in sync mode asks its remote collectors for a batch when the learner
asks for one, so the envs stand still while the learner learns. :class:`PrefetchingRayCollector`
asks for batch k+1 as soon as batch k has arrived, before handing batch k to the learner: the remote
collectors step their envs (on a core of their own) while the learner takes its gradient steps.

What each batch is collected with stays a function of the seed. Ray runs the calls of one caller
to one actor in the order they were made, and the learner's ``update_policy_weights_()`` (after
learning from batch k) is made after the request for batch k+1 and before the request for batch
k+2. So batch k+2 is collected with the weights learnt from batches 0..k, and every batch with
the weights of one batch earlier than without prefetching (batch 0 and 1 with the initial ones).
A batch asked for and not yet handed over when the run stops is dropped; a resumed run asks anew.
"""

from __future__ import annotations

from collections.abc import Iterator

import torch
from tensordict import TensorDictBase
from torchrl.collectors.distributed import RayCollector

__all__ = ["PrefetchingRayCollector"]


class PrefetchingRayCollector(RayCollector):
    """``RayCollector(..., sync=True)`` that keeps one batch of every remote collector in flight.

    Only the synchronous iterator prefetches (``RayCollector.iterator`` calls it with ``sync=True``;
    ``make_collector`` builds this class with nothing else)."""

    def _request(self) -> list:
        return [collector.next.remote() for collector in self.remote_collectors]

    def _sync_iterator(self) -> Iterator[TensorDictBase]:
        import ray

        pending = None
        while self.collected_frames < self.total_frames and not self._stop_event.is_set():
            if pending is None:  # the first batch, or the first after a pause: nothing was asked for yet
                pending = self._request()
            parts = ray.get(pending)  # in collector order, as RayCollector stacks them
            pending = None
            out = torch.stack(parts) if len(parts[0].batch_size) else torch.cat(parts)
            self.collected_frames += out.numel()
            if self.collected_frames < self.total_frames:
                pending = self._request()  # collected while the learner learns from `out`
            yield out
