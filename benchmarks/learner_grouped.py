"""Would one process learning K seeds at once be faster? K networks' steps as K calls, or as one grouped call.

    python benchmarks/learner_grouped.py [--seeds 2] [--batch 32] [--threads 1] [--rounds 5]

A gradient step's convolutions are small and overhead-bound on a CPU (docs/training.md,
"Throughput"), so K seeds' learners might share their calls: K networks of the default shape
(24 x 32 input, conv 8-16-16 ``stride2``, hidden 128) are one network whose convolutions have
``groups=K`` and whose head is a batched matrix product. This benchmark times, alternating in
rounds, forward + backward of:

* ``separate``: K :class:`~vertinav.modules.q_network.TSMQNetwork` calls on K batches;
* ``grouped``: the same work as one grouped network (temporal shift within each seed's channels);

and the same for the three convolutions alone. Medians of the rounds; last line
``separate_ms=<n> grouped_ms=<n> ratio=<separate / grouped> conv_ratio=<n>``: a ratio above 1
is a gain from grouping.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from torch import nn
from torch.nn import functional as F

from vertinav.modules.q_network import GEOMETRIES, TSMQNetwork

H, W, T, ACTIONS, CH, HIDDEN = 24, 32, 6, 10, (8, 16, 16), 128
CL = torch.channels_last


class GroupedTSM(nn.Module):
    """K default TSM networks as one: grouped convolutions, the shift within each seed's channels, a bmm head."""

    def __init__(self, k: int) -> None:
        super().__init__()
        self.k = k
        (k1, s1, p1), (k2, s2, p2), (k3, s3, p3) = GEOMETRIES["stride2"]
        c1, c2, c3 = CH
        self.conv1 = nn.Conv2d(k, k * c1, k1, s1, p1, groups=k)
        self.conv2 = nn.Conv2d(k * c1, k * c2, k2, s2, p2, groups=k)
        self.conv3 = nn.Conv2d(k * c2, k * c3, k3, s3, p3, groups=k)
        feat = T * c3 * 3 * 4
        self.fc_w = nn.Parameter(torch.randn(k, feat, HIDDEN) / feat ** 0.5)
        self.fc_b = nn.Parameter(torch.zeros(k, 1, HIDDEN))
        self.out_w = nn.Parameter(torch.randn(k, HIDDEN, 1 + ACTIONS) / HIDDEN ** 0.5)  # value, then advantages
        self.out_b = nn.Parameter(torch.zeros(k, 1, 1 + ACTIONS))
        self.to(memory_format=CL)

    @classmethod
    def from_networks(cls, nets: list[TSMQNetwork]) -> "GroupedTSM":
        """The grouped network that computes what ``nets`` compute, each on its own batch."""
        g = cls(len(nets))
        with torch.no_grad():
            for i in (1, 2, 3):
                conv = getattr(g, f"conv{i}")
                conv.weight.copy_(torch.cat([getattr(n, f"conv{i}").weight for n in nets]))
                conv.bias.copy_(torch.cat([getattr(n, f"conv{i}").bias for n in nets]))
            g.fc_w.copy_(torch.stack([n.head.fc.weight.T for n in nets]))
            g.fc_b.copy_(torch.stack([n.head.fc.bias[None] for n in nets]))
            g.out_w.copy_(torch.stack([torch.cat([n.head.value.weight, n.head.advantage.weight]).T for n in nets]))
            g.out_b.copy_(torch.stack([torch.cat([n.head.value.bias, n.head.advantage.bias])[None] for n in nets]))
        return g

    def _shift(self, y: torch.Tensor, b: int, c: int) -> torch.Tensor:
        """The forward shift (s = 5) as TemporalShift does it (a copy, then the moved channels written
        into it): the first c // 5 channels of each seed's frame t come from its frame t - 1."""
        bt, kc, h, w = y.shape
        y = y.reshape(b, T, self.k, c, h, w)
        f = c // 5
        out = y.clone()
        out[:, 1:, :, :f] = y[:, :-1, :, :f]
        out[:, :1, :, :f] = 0
        return out.reshape(bt, kc, h, w)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:  # [K, B, T, H, W] uint8 -> [K, B, actions]
        k, b = pixels.shape[:2]
        y = (pixels.float() / 255).permute(1, 2, 0, 3, 4).reshape(b * T, k, H, W).contiguous(memory_format=CL)
        y = self._shift(F.relu(self.conv1(y)), b, CH[0])
        y = self._shift(F.relu(self.conv2(y)), b, CH[1])
        y = F.relu(self.conv3(y))
        y = y.reshape(b, T, k, CH[2], 3, 4).permute(2, 0, 1, 3, 4, 5).reshape(k, b, -1)
        v_a = torch.baddbmm(self.out_b, F.relu(torch.baddbmm(self.fc_b, y, self.fc_w)), self.out_w)
        adv = v_a[..., 1:]
        return v_a[..., :1] + adv - adv.mean(-1, keepdim=True)


def median_ms(fn, rounds_out: list, calls: int = 20) -> None:
    t0 = time.perf_counter()
    for _ in range(calls):
        fn()
    rounds_out.append(1e3 * (time.perf_counter() - t0) / calls)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=2, help="K, the networks learned together")
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    if args.seeds < 2 or args.batch < 1 or args.threads < 1 or args.rounds < 1:
        ap.error("--seeds must be >= 2, and --batch, --threads, --rounds >= 1")
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    k, b = args.seeds, args.batch
    nets = [TSMQNetwork(ACTIONS, T, H, W, channels=CH, hidden=HIDDEN) for _ in range(k)]
    grouped = GroupedTSM.from_networks(nets)
    x = torch.randint(0, 256, (k, b, T, H, W), dtype=torch.uint8)
    convs = [[net.conv1, net.conv2, net.conv3] for net in nets]
    xs = [torch.rand(b * T, 1, H, W).contiguous(memory_format=CL) for _ in range(k)]
    xg = torch.cat(xs, 1).contiguous(memory_format=CL)

    def separate():
        sum(net(x[i]).square().mean() for i, net in enumerate(nets)).backward()

    def together():
        grouped(x).square().mean().backward()

    def conv_separate():
        total = 0
        for i in range(k):
            y = xs[i]
            for conv in convs[i]:
                y = F.relu(conv(y))
            total = total + y.square().mean()
        total.backward()

    def conv_together():
        y = xg
        for conv in (grouped.conv1, grouped.conv2, grouped.conv3):
            y = F.relu(conv(y))
        y.square().mean().backward()

    cases = {"separate": separate, "grouped": together, "conv_separate": conv_separate, "conv_grouped": conv_together}
    for fn in cases.values():
        fn()  # warm-up: oneDNN picks its kernels
    times = {name: [] for name in cases}
    for _ in range(args.rounds):
        for name, fn in cases.items():
            median_ms(fn, times[name])
    med = {name: statistics.median(v) for name, v in times.items()}
    print(f"{k} seeds, batch {b}, {args.threads} thread(s), forward + backward, median of {args.rounds} rounds:")
    print(f"  whole networks: {k} separate calls {med['separate']:.2f} ms, one grouped network {med['grouped']:.2f} ms")
    print(f"  convolutions:   {k} separate calls {med['conv_separate']:.2f} ms, grouped {med['conv_grouped']:.2f} ms")
    out = {"separate_ms": med["separate"], "grouped_ms": med["grouped"],
           "ratio": med["separate"] / med["grouped"], "conv_ratio": med["conv_separate"] / med["conv_grouped"]}
    print(" ".join(f"{key}={value:.2f}" for key, value in out.items()))
    return out


if __name__ == "__main__":
    main()
