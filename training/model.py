"""The networks: ``paper`` (PAPER.md's 2D CNN, as faithfully as it can be built) and ``compact``.

Both take normalised windows ``x (B, T, F)`` and return ``(mean (B, R), log_var (B, R))`` in
output units (severity / ``output_scale``). Regression, not softmax: the label is a vector of
per-rotor severities; a softmax over rotors cannot say "healthy", nor "two rotors damaged", nor
how badly (PAPER.md, "The network"). ``log_var`` is a per-rotor Gaussian variance head trained with
the NLL on a detached mean (``training.train``), so the mean stays a pure MSE fit, as in the paper,
and the interval is fitted on its own; its scale is then calibrated on held-out flights.

``compact`` is a temporal 1D CNN over the feature channels with global pooling, plus the rotor
channels relative to their mean (the physical signal of a damaged rotor: it spins faster and gets
more output than the others) and a skip path of window means: about 100x fewer multiply-adds than
``paper`` (``flops()``). Windows ``STRIDE`` states apart share most of their convolution outputs:
``forward_chunks`` computes a stretch of a flight's windows in one pass, the few outputs that read
a window's padding for each window (training with ``TrainConfig.chunk``).
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Sequence
from typing import Any

import torch
from torch import nn

from monitor.model.calibrate import rotor_log_effort, rotor_log_share


class PaperCNN(nn.Module):
    """Conv2d(3x3) 32/64/128 + ReLU + batch norm + 2x1 max-pool (time), dense 256, dropout 0.3."""

    def __init__(self, window: int, n_features: int, n_rotors: int, dropout: float = 0.3) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c_in, t = 1, window
        for c in (32, 64, 128):
            layers += [
                nn.Conv2d(c_in, c, 3, padding=1),
                nn.ReLU(),
                nn.BatchNorm2d(c),
                nn.MaxPool2d((2, 1)),
            ]
            c_in, t = c, t // 2
        self.features = nn.Sequential(*layers)
        self.dense = nn.Sequential(
            nn.Flatten(), nn.Linear(128 * t * n_features, 256), nn.ReLU(), nn.Dropout(dropout)
        )
        self.mean = nn.Linear(256, n_rotors)
        self.log_var = nn.Linear(256, n_rotors)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.dense(self.features(x.unsqueeze(1)))  # (B, 1, T, F) -> (B, 256)
        return self.mean(h), self.log_var(h)

    def l2_parameters(self) -> list[torch.Tensor]:
        """The kernels the paper's L2 1e-3 applies to (Keras kernel_regularizer)."""
        return [m.weight for m in self.features if isinstance(m, nn.Conv2d)]


CONV_KERNELS = (5, 5, 3)  # compact's convolutions, each of stride 2
STRIDE = 2 ** len(CONV_KERNELS)  # states between two outputs of the last convolution
RECEPTIVE = 1 + sum((k - 1) * 2**i for i, k in enumerate(CONV_KERNELS))  # states under one


def conv_stack(c_in: int, width: int) -> nn.Sequential:
    """The temporal convolutions of ``compact`` and ``shared``: ``CONV_KERNELS``, each of stride 2,
    with batch norm and ReLU."""
    layers: list[nn.Module] = []
    ch = c_in
    for k in CONV_KERNELS:
        layers += [
            nn.Conv1d(ch, width, k, stride=2, padding=k // 2),
            nn.BatchNorm1d(width),
            nn.ReLU(),
        ]
        ch = width
    return nn.Sequential(*layers)


class CompactCNN(nn.Module):
    """Temporal 1D CNN: channels = features + rotor deviations from the rotor mean."""

    def __init__(
        self,
        window: int,
        n_features: int,
        n_rotors: int,
        rotor_index: Sequence[int],
        width: int = 48,
        hidden: int = 64,
        dropout: float = 0.1,
        rotor_offset: float | None = None,
        rotor_scale: float | None = None,
        effort_zero: float = 0.0,
        feature_index: Sequence[int] | None = None,
        cg_basis: Sequence[Sequence[float]] | None = None,
    ) -> None:
        super().__init__()
        self.n_features = int(n_features)
        self.window = int(window)
        self.register_buffer("rotor_idx", torch.tensor(list(rotor_index), dtype=torch.long))
        # The input features fed directly (default all); the rotor-derived channels always are.
        feats = list(range(n_features)) if feature_index is None else list(feature_index)
        self.register_buffer("feat_idx", torch.tensor(feats, dtype=torch.long))
        # The same selections as runs of consecutive columns: slices, not gathers (a gather was
        # a quarter of the exported graph's time on one window; the outputs are identical).
        self._rotor_runs = _runs(list(rotor_index))
        self._feat_runs = _runs(feats)
        # With the rotor channels' normalisation (offset, scale) the network recovers the raw
        # effort and feeds each rotor's log share of it (throttle-independent, the physical
        # signature of damage) as extra channels.
        self.share = rotor_offset is not None and rotor_scale is not None
        self.rotor_offset = float(rotor_offset or 0.0)
        self.rotor_scale = float(rotor_scale or 1.0)
        self.effort_zero = float(effort_zero)
        # With ``cg_basis`` (R, k), the rotor patterns that a CG shift makes (the mixer's roll and
        # pitch factors: ``cg_free`` in a training config), the rotor-derived channels are
        # projected off them and off the rotor mean, and a channel of the rotor mean (the
        # throttle) is added: a network blind to where the CG sits. The raw rotor columns must
        # then not be direct inputs (they carry the pattern).
        self.cg_free = cg_basis is not None
        if cg_basis is not None:
            if set(rotor_index) & set(feats):
                raise ValueError("cg_basis: the rotor columns must not be among feature_index")
            b = torch.tensor([[1.0, *row] for row in cg_basis], dtype=torch.float64)  # (R, 1+k)
            if b.shape[0] != n_rotors:
                raise ValueError(f"cg_basis has {b.shape[0]} rows for {n_rotors} rotors")
            proj = torch.eye(n_rotors, dtype=torch.float64) - b @ torch.linalg.pinv(b)
            self.register_buffer("proj", proj.float())
        c_in = len(feats) + n_rotors * (2 if self.share else 1) + (1 if self.cg_free else 0)
        self.conv = conv_stack(c_in, width)
        self.head = nn.Sequential(
            nn.Linear(2 * width + c_in, hidden), nn.ReLU(), nn.Dropout(dropout)
        )
        self.mean = nn.Linear(hidden, n_rotors)
        self.log_var = nn.Linear(hidden, n_rotors)

    def channels(self, x: torch.Tensor) -> torch.Tensor:
        """The network's input channels ``(B, C, T)`` of ``x (B, T, F)``, state by state."""
        rotors = _select(x, self._rotor_runs)  # (B, T, R)
        if self.cg_free:
            dev = (rotors @ self.proj) * 4.0  # the projection is symmetric
        else:
            dev = (rotors - rotors.mean(dim=2, keepdim=True)) * 4.0
        parts = [*(x[:, :, a:b] for a, b in self._feat_runs), dev]
        if self.share:
            effort = rotors * self.rotor_scale + (self.rotor_offset - self.effort_zero)
            if self.cg_free:
                parts.append((rotor_log_effort(effort) @ self.proj) * 20.0)
            else:
                parts.append(rotor_log_share(effort) * 20.0)
        if self.cg_free:
            parts.append(rotors.mean(dim=2, keepdim=True))
        return torch.cat(parts, dim=2).transpose(1, 2)  # (B, C, T)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.channels(x)
        c = self.conv(h)  # (B, W, T/8)
        z = self.head(_pool(c, h.mean(dim=2)))
        return self.mean(z), self.log_var(z)

    def forward_chunks(self, x: torch.Tensor, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Outputs ``(B * n, R)`` of the ``n`` windows in each chunk ``x (B, T + STRIDE (n - 1),
        F)`` (window ``j`` of a chunk starts at its state ``STRIDE j``; rows in chunk order):
        ``forward`` on each window, with each convolution computed once per chunk and the few
        outputs that read a window's padding computed for each window)."""
        if x.shape[1] != self.window + STRIDE * (n - 1):
            raise ValueError(
                f"a chunk of {n} windows has {self.window + STRIDE * (n - 1)} "
                f"states, not {x.shape[1]}"
            )
        h = self.channels(x)
        per = self._padded_chunks(h, n)
        skip_path = nn.functional.avg_pool1d(h, self.window, STRIDE)  # (B, C, n)
        pooled = _pool(per, skip_path)  # (B, *, n)
        z = self.head(pooled.transpose(1, 2).reshape(-1, pooled.shape[1]))
        return self.mean(z), self.log_var(z)

    def _padded_chunks(self, h: torch.Tensor, n: int) -> torch.Tensor:
        """The network on ``n`` windows of a stretch ``h (B, C, L)``: each convolution runs
        once over the stretch, which gives every window's outputs whose inputs are the window's
        own (the stretch's output at the window's position plus its offset); the few outputs
        that read the window's padding, or such outputs of the layer below (per layer 2, 3 and 3
        of 50, 25 and 13: the window's first and last ones), are computed for each window from
        its own inputs, gathered in one index per layer. Batch norm normalises both kinds
        together, as window by window it normalises every output of the batch. Returns
        ``(B, W, n, P)``."""
        b = h.shape[0]
        act, own = h, torch.empty(b, h.shape[1], 0, dtype=h.dtype, device=h.device)
        convs = tuple(
            (c.kernel_size[0], int(c.padding[0]), c.stride[0])
            for c in self.conv
            if isinstance(c, nn.Conv1d)
        )
        plan = _edge_plan(self.window, n, convs, str(h.device))
        layers = list(self.conv)
        for (gather_idx, n_own), li in zip(plan[:-1], range(0, len(layers), 3), strict=True):
            conv, bn, relu = layers[li : li + 3]
            assert isinstance(conv, nn.Conv1d)
            # source: the stretch's activations, the windows' own ones, a zero (the padding),
            # position-major so that each own output's inputs are one row (taps, channels) and
            # all of them one matrix product with the kernel
            src = torch.cat([act, own, act.new_zeros(b, act.shape[1], 1)], dim=2)
            src = src.transpose(1, 2).contiguous()  # (B, L + n A + 1, C)
            rows = src.index_select(1, gather_idx)  # index_add_ backward
            rows = rows.reshape(-1, conv.kernel_size[0] * src.shape[2])  # (B n A, k C)
            kernel = conv.weight.permute(0, 2, 1).reshape(conv.out_channels, -1)  # (W, k C)
            z_own = torch.addmm(conv.bias, rows, kernel.t())  # type: ignore[arg-type]
            z_own = z_own.reshape(b, -1, conv.out_channels).transpose(1, 2)  # (B, W, n A)
            z_all = conv(act)  # (B, W, L')
            y = relu(bn(torch.cat([z_all, z_own], dim=2)))
            act, own = y[:, :, : z_all.shape[2]], y[:, :, z_all.shape[2] :]
            assert own.shape[2] == n * n_own
        final_idx, _ = plan[-1]
        out = torch.cat([act, own], dim=2).index_select(2, final_idx)
        return out.reshape(b, act.shape[1], n, -1)  # (B, W, n, P)

    def l2_parameters(self) -> list[torch.Tensor]:
        return []


@functools.lru_cache(maxsize=32)
def _edge_plan(
    window: int, n: int, convs: tuple[tuple[int, int, int], ...], device: str = "cpu"
) -> list[tuple[torch.Tensor, int]]:
    """Index plan of ``CompactCNN._padded_chunks`` for ``n`` windows ``STRIDE`` states apart and
    convolutions ``(kernel, padding, stride)``: per layer, the index (flat, ``n * A`` rows of
    ``k``) of each own output's inputs into ``[stretch activations (L), own activations
    (n * A_below), zero]`` and the count ``A`` of own outputs (the window's outputs that read its
    padding, or such outputs below); last, the index (flat, ``n`` rows of ``P``) of every
    window's final outputs into ``[stretch, own]``. The indices are made on ``device`` once (the
    cache's key), not copied there at every step."""
    plan: list[tuple[torch.Tensor, int]] = []
    length, shift, below = window, STRIDE, []  # below: the own positions of the layer below
    stretch = window + STRIDE * (n - 1)  # the stretch's length at this layer's input
    for k, pad, st in convs:
        if shift % st:
            raise ValueError(f"windows {STRIDE} states apart do not share outputs at stride {st}")
        out_len = (length + 2 * pad - k) // st + 1
        slot = {j: a for a, j in enumerate(below)}
        own = [
            i
            for i in range(out_len)
            if any(j < 0 or j >= length or j in slot for j in range(st * i - pad, st * i - pad + k))
        ]
        zero = stretch + n * len(below)
        rows = []
        for m in range(n):
            for i in own:
                row = []
                for j in range(st * i - pad, st * i - pad + k):
                    if j < 0 or j >= length:
                        row.append(zero)
                    elif j in slot:
                        row.append(stretch + m * len(below) + slot[j])
                    else:
                        row.append(j + shift * m)
                rows.append(row)
        plan.append((torch.tensor(rows, dtype=torch.long, device=device).flatten(), len(own)))
        stretch = (stretch + 2 * pad - k) // st + 1
        length, shift, below = out_len, shift // st, own
    slot = {j: a for a, j in enumerate(below)}
    final = [
        [stretch + m * len(below) + slot[i] if i in slot else i + shift * m for i in range(length)]
        for m in range(n)
    ]
    plan.append((torch.tensor(final, dtype=torch.long, device=device).flatten(), 0))
    return plan


def _pool(c: torch.Tensor, window_mean: torch.Tensor) -> torch.Tensor:
    """The head's input: mean and max of the convolution outputs ``c (B, W, ..., P)`` over their
    ``P`` positions, then the window mean of the channels."""
    return torch.cat([c.mean(dim=-1), c.amax(dim=-1), window_mean], dim=1)


class FusedCompact(nn.Module):
    """A ``CompactCNN`` for inference, the same function with fewer graph nodes (``fused``).

    The network's input channels ``h`` are a linear map ``A`` of ``g = [x, L]`` (every input
    column, and each rotor's log effort ``L``): a feature column is a column of ``x``, a rotor
    deviation ``4 (rotor_r - mean rotor)`` and a log share ``20 (L_r - mean L)`` are centring
    rows. Both layers that read ``h`` are linear in it (the first convolution, whose zero padding
    maps to zero padding, and the head's window-mean skip path), so ``A`` folds into their
    weights and the graph reads ``g`` directly: no slices of the features, no means over rotors,
    no scalings. ``L`` is taken relative to the effort ``E0 = rotor_offset - effort_zero``
    (a constant, which the centring cancels) so that it stays near 0 in float32.
    """

    def __init__(self, net: CompactCNN) -> None:
        super().__init__()
        conv1 = net.conv[0]
        head1 = net.head[0]
        assert isinstance(conv1, nn.Conv1d) and isinstance(head1, nn.Linear)
        n_features = net.n_features
        rotor_idx = [int(i) for i in net.rotor_idx.tolist()]
        feats = [int(i) for i in net.feat_idx.tolist()]
        r = len(rotor_idx)
        self.share = net.share
        self.log_gain = self.log_floor = 1.0  # unused without share channels
        self._rotor_runs = net._rotor_runs
        g = n_features + (r if self.share else 0)
        rows = len(feats) + r * (2 if self.share else 1) + (1 if net.cg_free else 0)
        a = torch.zeros(rows, g, dtype=torch.float64)
        for c, col in enumerate(feats):
            a[c, col] = 1.0
        if net.cg_free:
            centre = net.proj.double()
            a[-1, rotor_idx] = 1.0 / r  # the rotor mean
        else:
            centre = torch.eye(r, dtype=torch.float64) - 1.0 / r
        a[len(feats) : len(feats) + r][:, rotor_idx] = 4.0 * centre
        if self.share:
            a[len(feats) + r : len(feats) + 2 * r, n_features:] = 20.0 * centre
            e0 = net.rotor_offset - net.effort_zero
            # log(max(z * scale + e0, 1)) - log(e0) = log(max(z * scale / e0 + 1, 1 / e0))
            self.log_gain = net.rotor_scale / e0
            self.log_floor = 1.0 / e0
        w = conv1.weight.detach().double()  # (W, C, k)
        self.conv1 = nn.Conv1d(
            g,
            conv1.out_channels,
            conv1.kernel_size[0],
            stride=conv1.stride[0],
            padding=conv1.padding[0],
        )
        with torch.no_grad():
            self.conv1.weight.copy_(torch.einsum("ock,cg->ogk", w, a).float())
            assert conv1.bias is not None
            self.conv1.bias.copy_(conv1.bias.detach())
        self.rest = nn.Sequential(*list(net.conv)[1:])
        width = conv1.out_channels
        pooled = 2 * width  # the head's columns that read the convolutions
        wh = head1.weight.detach().double()  # (hidden, 2W + C)
        self.head1 = nn.Linear(pooled + g, head1.out_features)
        with torch.no_grad():
            self.head1.weight.copy_(torch.cat([wh[:, :pooled], wh[:, pooled:] @ a], 1).float())
            self.head1.bias.copy_(head1.bias.detach())
        self.head_rest = nn.Sequential(*list(net.head)[1:])
        self.mean = net.mean
        self.log_var = net.log_var

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = _fused_input(x, self.share, self._rotor_runs, self.log_gain, self.log_floor)
        c = self.rest(self.conv1(h))
        z = self.head_rest(self.head1(_pool(c, h.mean(dim=2))))
        return self.mean(z), self.log_var(z)


def _fused_input(
    x: torch.Tensor,
    share: bool,
    rotor_runs: Sequence[tuple[int, int]],
    log_gain: float,
    log_floor: float,
) -> torch.Tensor:
    """The fused forms' input ``g = [x, L]`` as ``(B, G, T)``: every column, and each rotor's log
    effort relative to ``E0`` (``FusedCompact``) when the network has share channels."""
    if share:
        rotors = _select(x, rotor_runs)
        log_e = rotor_log_effort(rotors * log_gain + 1.0, floor=log_floor)
        x = torch.cat([x, log_e], dim=2)
    return x.transpose(1, 2)


def _fold_bn(conv: nn.Conv1d, bn: nn.BatchNorm1d) -> tuple[torch.Tensor, torch.Tensor]:
    """The weight and bias (float64) of ``bn(conv(x))`` as one convolution (inference)."""
    assert bn.running_mean is not None and bn.running_var is not None and conv.bias is not None
    g = bn.weight.detach().double() / torch.sqrt(bn.running_var.double() + bn.eps)
    w = conv.weight.detach().double() * g[:, None, None]
    b = (conv.bias.detach().double() - bn.running_mean.double()) * g + bn.bias.detach().double()
    return w, b


class FusedEnsemble(nn.Module):
    """An ``Ensemble`` of ``compact`` members of one shape for inference, side by side in one
    network: the same function as the members' ``FusedCompact`` forms averaged, in the node count
    of one. The first convolution of every member reads the same input, so theirs are one
    convolution with ``K W`` outputs; the next ones are grouped (``groups=K``: member ``k`` reads
    only its own channels); batch norm is folded into each convolution; the head's first layer
    is one block matrix over the pooled channels of all members and the shared window mean, and
    the output layers one block-diagonal matrix giving every member's mean and log-variance.
    ``benchmarks/bench_train.py`` measures it against the members' graphs side by side: the
    convolutions' arithmetic, the same in both forms, is most of the time."""

    def __init__(self, ens: Ensemble) -> None:
        super().__init__()
        fs = [FusedCompact(m) for m in ens.members]  # type: ignore[arg-type]
        f0 = fs[0]
        self.k = k = len(fs)
        self.n_rotors = r = ens.n_rotors
        self.share, self._rotor_runs = f0.share, f0._rotor_runs
        self.log_gain, self.log_floor = f0.log_gain, f0.log_floor
        convs: list[nn.Conv1d] = []
        for layer in range(len(CONV_KERNELS)):
            pairs = [_conv_bn(f, layer) for f in fs]
            ws, bs = zip(*(_fold_bn(c, b) for c, b in pairs), strict=True)
            c0 = pairs[0][0]
            conv = nn.Conv1d(
                c0.in_channels * (1 if layer == 0 else k),
                c0.out_channels * k,
                c0.kernel_size[0],
                stride=c0.stride[0],
                padding=c0.padding[0],
                groups=1 if layer == 0 else k,
            )
            with torch.no_grad():
                conv.weight.copy_(torch.cat(ws).float())
                conv.bias.copy_(torch.cat(bs).float())
            convs.append(conv)
        self.convs = nn.ModuleList(convs)
        w = convs[0].out_channels // k  # one member's width
        hidden = f0.head1.out_features
        g = f0.head1.in_features - 2 * w  # the window mean's columns
        parts = 2
        head = torch.zeros(k * hidden, parts * k * w + g, dtype=torch.float64)
        out = torch.zeros(2 * k * r, k * hidden, dtype=torch.float64)
        for j, f in enumerate(fs):
            wh = f.head1.weight.detach().double()
            rows = slice(j * hidden, (j + 1) * hidden)
            for p in range(parts):  # mean and max of member j's channels
                head[rows, p * k * w + j * w : p * k * w + (j + 1) * w] = wh[:, p * w : (p + 1) * w]
            head[rows, parts * k * w :] = wh[:, parts * w :]
            out[j * r : (j + 1) * r, rows] = f.mean.weight.detach().double()
            out[(k + j) * r : (k + j + 1) * r, rows] = f.log_var.weight.detach().double()
        self.head1 = nn.Linear(head.shape[1], head.shape[0])
        self.out = nn.Linear(out.shape[1], out.shape[0])
        with torch.no_grad():
            self.head1.weight.copy_(head.float())
            self.head1.bias.copy_(torch.cat([f.head1.bias.detach() for f in fs]))
            self.out.weight.copy_(out.float())
            self.out.bias.copy_(
                torch.cat(
                    [*(f.mean.bias.detach() for f in fs), *(f.log_var.bias.detach() for f in fs)]
                )
            )

    @staticmethod
    def fits(ens: Ensemble) -> bool:
        """Whether the members are ``compact`` networks of one shape (else each is fused alone)."""
        ms = [m for m in ens.members if isinstance(m, CompactCNN)]
        if len(ms) != len(ens.members):
            return False

        def shape(m: CompactCNN) -> tuple[Any, ...]:
            return (
                m.window,
                m.n_features,
                m.share,
                m.rotor_offset,
                m.rotor_scale,
                m.effort_zero,
                m._rotor_runs,
                m._feat_runs,
                m.cg_free,
                [tuple(p.shape) for p in m.parameters()],
            )

        m0 = ms[0]
        same_cg = not m0.cg_free or all(torch.equal(m.proj, m0.proj) for m in ms)  # type: ignore[arg-type]
        return same_cg and all(shape(m) == shape(m0) for m in ms)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = _fused_input(x, self.share, self._rotor_runs, self.log_gain, self.log_floor)
        c = h
        for conv in self.convs:
            c = torch.relu(conv(c))
        z = torch.relu(self.head1(_pool(c, h.mean(dim=2))))
        o = self.out(z).reshape(-1, 2, self.k, self.n_rotors)  # (B, mean | log_var, K, R)
        means = o[:, 0]
        mean = means.mean(dim=1)
        var = torch.exp(o[:, 1].clamp(-12.0, 8.0)).mean(dim=1)
        var = var + ((means - mean[:, None]) ** 2).mean(dim=1)
        return mean, torch.log(var)


def _conv_bn(f: FusedCompact, layer: int) -> tuple[nn.Conv1d, nn.BatchNorm1d]:
    """Convolution ``layer`` of a fused member and the batch norm after it."""
    if layer == 0:
        conv, bn = f.conv1, f.rest[0]
    else:
        conv, bn = f.rest[3 * layer - 1], f.rest[3 * layer]
    assert isinstance(conv, nn.Conv1d) and isinstance(bn, nn.BatchNorm1d)
    return conv, bn


def fused(model: nn.Module) -> nn.Module:
    """The inference form of a network (``FusedCompact`` for ``compact``; ``FusedEnsemble`` for
    an ensemble of ``compact`` members of one shape, else each member fused alone); other
    networks as they are. The caller's network is not changed."""
    if isinstance(model, CompactCNN):
        return FusedCompact(model).eval()
    if isinstance(model, Ensemble):
        if FusedEnsemble.fits(model):
            return FusedEnsemble(model).eval()
        out = copy.deepcopy(model)
        out.members = nn.ModuleList(fused(m) for m in model.members)
        return out.eval()
    return model


def _runs(index: Sequence[int]) -> list[tuple[int, int]]:
    """``[3, 4, 6, 7, 8]`` -> ``[(3, 5), (6, 9)]``: the index as half-open runs of columns."""
    runs: list[tuple[int, int]] = []
    for i in index:
        if runs and runs[-1][1] == i:
            runs[-1] = (runs[-1][0], i + 1)
        else:
            runs.append((i, i + 1))
    return runs


def _select(x: torch.Tensor, runs: Sequence[tuple[int, int]]) -> torch.Tensor:
    parts = [x[:, :, a:b] for a, b in runs]
    return parts[0] if len(parts) == 1 else torch.cat(parts, dim=2)


class Ensemble(nn.Module):
    """Members on the same input, averaged inside one graph (one ONNX file, the same contract).

    ``mean``: the members' average. ``log_var``: the log of the mixture's variance, the mean of
    the members' variances plus the spread of their means (so disagreement widens the interval).
    """

    def __init__(self, members: Sequence[dict[str, Any]]) -> None:
        super().__init__()
        if not members:
            raise ValueError("an ensemble needs at least one member")
        self.members = nn.ModuleList(build_model(m["arch"], m["args"]) for m in members)
        self.n_rotors = int(self.members[0].mean.out_features)  # type: ignore[arg-type]

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        outs = [m(x) for m in self.members]
        means = torch.stack([o[0] for o in outs])  # (K, B, R)
        var = torch.stack([torch.exp(o[1].clamp(-12.0, 8.0)) for o in outs]).mean(dim=0)
        mean = means.mean(dim=0)
        var = var + ((means - mean) ** 2).mean(dim=0)
        return mean, torch.log(var)

    def l2_parameters(self) -> list[torch.Tensor]:
        return []


SHARED_BODY = ("roll", "pitch", "u", "v", "w", "p", "q", "r")  # the features ``shared`` reads


class RotorShared(nn.Module):
    """One network for every frame: the same weights judge each rotor from what that rotor sees.

    Per rotor and state, channels made with the frame's geometry (each motor's mixer roll and
    pitch factors and its spin, ``monitor.pipeline.frames``): its log share of the motor effort;
    the outputs' roll/pitch demand along its own direction (the loop asks for the moment a weak
    rotor no longer gives) and the yaw demand times its spin; attitude, body rates and
    velocities projected on its direction (roll and p on its roll factor, pitch and q on its
    pitch factor, yaw rate times its spin); the climb rate and the throttle (the mean log
    effort). A temporal CNN with weights shared by every rotor maps each rotor's channels to its
    severity. The geometry is a buffer: ``retarget`` gives the same weights for another frame,
    so a new frame needs no new training (``fdi-train export --frame``).
    """

    FRAME_BUFFERS = frozenset({"rotor_idx", "body_idx", "b", "spin", "along"})  # not weights

    def __init__(
        self,
        window: int,
        n_features: int,
        n_rotors: int,
        rotor_index: Sequence[int],
        geometry: Sequence[Sequence[float]],
        feature_index: Sequence[int],
        width: int = 48,
        hidden: int = 64,
        dropout: float = 0.1,
        rotor_offset: float = 0.0,
        rotor_scale: float = 1.0,
        effort_zero: float = 0.0,
    ) -> None:
        super().__init__()
        if len(feature_index) != len(SHARED_BODY):
            raise ValueError(f"shared: features must be {', '.join(SHARED_BODY)} in that order")
        if len(geometry) != n_rotors or len(rotor_index) != n_rotors:
            raise ValueError(f"shared: {len(geometry)} motors of geometry for {n_rotors} rotors")
        self.window, self.n_features = int(window), int(n_features)
        self.hparams = {"width": width, "hidden": hidden, "dropout": dropout}
        self.rotor_offset, self.rotor_scale = float(rotor_offset), float(rotor_scale)
        self.effort_zero = float(effort_zero)
        self.register_buffer("rotor_idx", torch.tensor(list(rotor_index), dtype=torch.long))
        self.register_buffer("body_idx", torch.tensor(list(feature_index), dtype=torch.long))
        g = torch.tensor([list(m) for m in geometry], dtype=torch.float64)  # (R, 3)
        b = g[:, :2]
        self.register_buffer("b", b.float())  # (R, 2) roll and pitch factors
        self.register_buffer("spin", g[:, 2].float())  # (R,)
        # outputs' log shares -> roll/pitch demand (2,), then along each rotor's unit direction
        self.register_buffer(
            "along", (b / b.norm(dim=1, keepdim=True) @ torch.linalg.pinv(b)).float()
        )
        c_in = 10
        self.conv = conv_stack(c_in, width)
        self.head = nn.Sequential(
            nn.Linear(2 * width + c_in, hidden), nn.ReLU(), nn.Dropout(dropout)
        )
        self.mean = nn.Linear(hidden, 1)
        self.log_var = nn.Linear(hidden, 1)

    def channels(self, x: torch.Tensor) -> torch.Tensor:
        """Each rotor's channels ``(B R, C, T)`` of ``x (B, T, F)``."""
        bsz, t, _ = x.shape
        r = self.rotor_idx.shape[0]
        rotors = x.index_select(2, self.rotor_idx)  # (B, T, R)
        effort = rotors * self.rotor_scale + (self.rotor_offset - self.effort_zero)
        log_e = torch.log(torch.clamp(effort, min=1.0))
        share = log_e - log_e.mean(dim=2, keepdim=True)  # (B, T, R)
        demand = share @ self.along.t()  # (B, T, R): roll/pitch demand along each rotor
        yaw = (share * self.spin).mean(dim=2, keepdim=True) * self.spin
        body = x.index_select(2, self.body_idx)  # (B, T, 8): roll pitch u v w p q r
        rf, pf = self.b[:, 0], self.b[:, 1]
        roll, pitch, u, v, w, p, q, rr = (body[:, :, k : k + 1] for k in range(8))
        parts = [
            share * 20.0,
            demand * 20.0,
            yaw * 20.0,
            roll * rf + pitch * pf,
            p * rf + q * pf,
            rr * self.spin,
            v * rf + u * pf,
            w.expand(bsz, t, r),
            (log_e.mean(dim=2, keepdim=True) - 6.0).expand(bsz, t, r),
            (share * 20.0).mean(dim=1, keepdim=True).expand(bsz, t, r),  # the window's share
        ]
        h = torch.stack(parts, dim=3)  # (B, T, R, C)
        return h.permute(0, 2, 3, 1).reshape(bsz * r, len(parts), t)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        r = self.rotor_idx.shape[0]
        h = self.channels(x)
        z = self.head(_pool(self.conv(h), h.mean(dim=2)))
        return self.mean(z).reshape(-1, r), self.log_var(z).reshape(-1, r)

    def l2_parameters(self) -> list[torch.Tensor]:
        return []


def retarget(
    model: RotorShared,
    frame: str,
    rotor_index: Sequence[int],
    feature_index: Sequence[int],
    n_features: int,
) -> RotorShared:
    """The same trained weights for another frame (its geometry, rotor and body columns)."""
    out = RotorShared(
        model.window,
        n_features,
        len(rotor_index),
        rotor_index,
        shared_geometry(frame),
        feature_index,
        rotor_offset=model.rotor_offset,
        rotor_scale=model.rotor_scale,
        effort_zero=model.effort_zero,
        **model.hparams,
    )
    state = {k: v for k, v in model.state_dict().items() if k not in RotorShared.FRAME_BUFFERS}
    out.load_state_dict(state, strict=False)
    return out.eval()


def shared_geometry(frame: str) -> list[list[float]]:
    """Each motor's mixer roll and pitch factors and its spin (+1 CCW), in motor order."""
    from monitor.pipeline.frames import frame_by_name

    return [[m.roll, m.pitch, float(m.rotation)] for m in frame_by_name(frame).motors]


ARCHS = ("paper", "compact", "shared")


def build_model(arch: str, args: dict[str, Any]) -> nn.Module:
    """The network for ``arch`` from its arguments (stored in checkpoints)."""
    if arch == "paper":
        return PaperCNN(**args)
    if arch == "compact":
        return CompactCNN(**args)
    if arch == "shared":
        return RotorShared(**args)
    if arch == "ensemble":
        return Ensemble(args["members"])
    raise ValueError(f"unknown model {arch!r} ({', '.join(ARCHS)})")


def cg_basis(frame: str, yaw: bool = False) -> list[list[float]]:
    """The rotor patterns (R, 2) that a shift of the CG makes on ``frame``: its mixer's roll and
    pitch factors (the thrust a moment about each axis asks of each rotor; ``monitor.pipeline.frames``).
    With ``yaw`` (R, 3), its yaw factors too: every pattern a moment on the airframe makes
    (``moment_free`` in a training config, ``training.noisefloor.moment_free``)."""
    from monitor.pipeline.frames import frame_by_name

    return [[m.roll, m.pitch, *((m.yaw,) if yaw else ())] for m in frame_by_name(frame).motors]


def model_args(
    arch: str,
    window: int,
    n_features: int,
    n_rotors: int,
    rotor_index: Sequence[int],
    extra: dict[str, Any] | None = None,
    frame: str | None = None,
) -> dict[str, Any]:
    """The network's constructor arguments; a config's ``cg_free: true`` becomes the CG
    patterns of ``frame`` (``cg_basis``), the data's frame, and ``moment_free: true`` every
    moment's (roll, pitch and yaw)."""
    args: dict[str, Any] = {"window": window, "n_features": n_features, "n_rotors": n_rotors}
    if arch in ("compact", "shared"):
        args["rotor_index"] = list(rotor_index)
    if arch == "shared":
        if frame is None:
            raise ValueError("shared needs the data's frame")
        args["geometry"] = shared_geometry(frame)
    extra = dict(extra or {})
    cg_free, moment_free = extra.pop("cg_free", False), extra.pop("moment_free", False)
    if cg_free or moment_free:
        if frame is None:
            raise ValueError(
                f"{'moment_free' if moment_free else 'cg_free'} needs the data's frame"
            )
        extra["cg_basis"] = cg_basis(frame, yaw=bool(moment_free))
    args.update(extra)
    return args


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def flops(model: nn.Module, window: int, n_features: int) -> int:
    """Multiply-adds of one window's forward pass (conv and linear layers)."""
    total = 0

    def conv_hook(m: nn.Module, _inp: Any, out: torch.Tensor) -> None:
        nonlocal total
        if isinstance(m, (nn.Conv1d, nn.Conv2d)):
            k = m.weight[0].numel()  # in/groups * kernel
            total += int(out[0].numel() * k)
        elif isinstance(m, nn.Linear):
            total += int(m.in_features * m.out_features)

    hooks = [
        m.register_forward_hook(conv_hook)
        for m in model.modules()
        if isinstance(m, (nn.Conv1d, nn.Conv2d, nn.Linear))
    ]
    was = model.training
    model.eval()
    with torch.no_grad():
        model(torch.zeros(1, window, n_features))
    model.train(was)
    for h in hooks:
        h.remove()
    return total
