"""Incremental occlusion of a convolutional network: propagate only what a black patch changes.

A ``window`` x ``window`` black patch changes a convolution's output only inside a small box (its
receptive-field footprint), and that box only changes a small box of the next convolution, and so
on. For the Table I network (four Conv2D 4x4, stride 2, padding 1) and a 4x4 patch the changed box
is at most 4 x 4 at every level (of 32, 16, 8 and 4 pixels a side), so a patched image needs
about 7 MFLOP instead of the 51 MFLOP of a full forward pass.

The network is linear between its ReLUs, so this module propagates the *change* a patch makes
rather than the patched activations: with ``z`` a pre-activation of the unpatched image (computed
once) and ``dz`` its change,

- a convolution's change is the convolution (weights only, no bias) of the change below;
- a ReLU's change is ``relu(z + dz) - relu(z)``, evaluated by cases (:func:`relu_change`) so that
  its rounding error scales with ``dz``, not with ``z``;
- the first layer's change is ``-x`` on the patch (black minus the image);
- dense layers and the heads are linear: the change of an output is its weights times the change
  of its input.

So the change of each output, ``f(x_P) - f(x)``, comes out with a rounding error proportional to the
change itself, where the difference of two full fp32 forward passes (what Captum computes) carries
the rounding error of the outputs' magnitude: the maps are at least as close to the exact values as
Captum's own.

For every patch position and every convolution the change is computed on a fixed-size *window* of
the output (the largest changed box over all positions, placed over the position's box and clamped
to the map), from the change of the layer below pasted into a zero window over its receptive field
(values outside it are exactly zero). The pastes and the gathers of the unpatched pre-activations
are single ``index_copy_`` / ``index_select`` calls on channels-last rows over every patch position
of a chunk at once, and the convolutions run on the windows in channels-last layout.

Supported: trunks of ``Conv2d`` (zero padding, no dilation, no groups) + ``ReLU`` pairs followed by
``Flatten``, ``Linear`` and ``ReLU`` modules, with ``Linear`` heads (:func:`conv_stack`); callers fall
back to plain forward passes otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

#: Patch positions (times images) per chunk: windows of one chunk stay a few MiB per layer.
CHUNK: int = 512
#: Modules the trunk may hold after its (Conv2d, ReLU) pairs.
TAIL_MODULES: tuple[type[nn.Module], ...] = (nn.Flatten, nn.Linear, nn.ReLU)


def conv_stack(trunk: nn.Module) -> tuple[list[nn.Conv2d], list[nn.Module]] | None:
    """Split a ``nn.Sequential`` trunk into its leading (Conv2d, ReLU) pairs and the rest, or None.

    None where the trunk is not a Sequential, has no leading convolution, a convolution has a
    padding mode other than zeros, dilation, groups, or a string padding, or the rest holds other
    modules than :data:`TAIL_MODULES` (``Flatten`` only over all but the batch dimension).
    """
    if not isinstance(trunk, nn.Sequential):
        return None
    mods = list(trunk)
    convs: list[nn.Conv2d] = []
    i = 0
    while i + 1 < len(mods) and isinstance(mods[i], nn.Conv2d) and isinstance(mods[i + 1], nn.ReLU):
        conv = mods[i]
        assert isinstance(conv, nn.Conv2d)
        ok = (
            conv.padding_mode == "zeros"
            and not isinstance(conv.padding, str)
            and tuple(conv.dilation) == (1, 1)
            and conv.groups == 1
        )
        if not ok:
            return None
        convs.append(conv)
        i += 2
    tail = mods[i:]
    if not convs or not all(isinstance(m, TAIL_MODULES) for m in tail):
        return None
    if any(isinstance(m, nn.Flatten) and (m.start_dim, m.end_dim) != (1, -1) for m in tail):
        return None
    return convs, tail


@dataclass(frozen=True)
class Axis:
    """One layer's geometry along one image axis, for every patch start (rows or columns).

    Attributes:
        kernel: the convolution's kernel size along this axis.
        stride: its stride along this axis.
        pad: its zero padding on each side along this axis.
        n_in: the layer's input size along this axis (unpadded).
        n_out: its output size along this axis.
        width: output window size (the same for every patch position).
        offset: (P,) output window start per patch start.
    """

    kernel: int
    stride: int
    pad: int
    n_in: int
    n_out: int
    width: int
    offset: torch.Tensor

    @property
    def span(self) -> int:
        """Input window size (padded coordinates) that the output window reads."""
        return (self.width - 1) * self.stride + self.kernel


def changed_box(
    lo: torch.Tensor, hi: torch.Tensor, k: int, s: int, p: int, n_out: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Output index range [lo', hi') a change of the input on [lo, hi) can reach (per element).

    Output i reads the inputs ``i * s - p .. i * s - p + k - 1``.

    >>> lo, hi = changed_box(torch.tensor([10]), torch.tensor([14]), 4, 2, 1, 32)
    >>> lo.tolist(), hi.tolist()
    ([4], [8])
    """
    new_lo = torch.div(lo + p - k + 1 + s - 1, s, rounding_mode="floor").clamp(min=0)  # ceil((lo + p - k + 1) / s)
    new_hi = (torch.div(hi - 1 + p, s, rounding_mode="floor") + 1).clamp(max=n_out)
    return new_lo, torch.maximum(new_hi, new_lo)


def axis_plan(convs: Sequence[nn.Conv2d], dim: int, size: int, starts: torch.Tensor, window: int) -> list[Axis]:
    """The windows of every convolution along one axis (``dim`` 0: rows, 1: columns) for patch starts."""
    lo, hi = starts, (starts + window).clamp(max=size)
    plan: list[Axis] = []
    n_in = size
    for conv in convs:
        k, s, p = conv.kernel_size[dim], conv.stride[dim], int(conv.padding[dim])
        n_out = (n_in + 2 * p - k) // s + 1
        lo, hi = changed_box(lo, hi, k, s, p, n_out)
        width = max(1, min(n_out, int((hi - lo).max())))
        offset = lo.clamp(max=n_out - width)
        plan.append(Axis(k, s, p, n_in, n_out, width, offset))
        n_in = n_out
    return plan


def paste_targets(
    prev_offset: torch.Tensor, prev_width: int, prev_n: int, axis: Axis
) -> tuple[torch.Tensor, torch.Tensor]:
    """Where the layer below's window lands in this layer's input window: (P, prev_width) index, validity.

    Invalid: outside the input window (not needed) or outside the image (a patch cut at the border).
    """
    src = prev_offset[:, None] + torch.arange(prev_width)  # unpadded input coordinates
    target = src + axis.pad - axis.offset[:, None] * axis.stride
    valid = (src < prev_n) & (target >= 0) & (target < axis.span)
    return target, valid


def channel_rows(activation: torch.Tensor) -> torch.Tensor:
    """(N, C, H, W) -> (N * H * W, C): one row of channels per pixel."""
    return activation.permute(0, 2, 3, 1).reshape(-1, activation.shape[1])


def relu_change(pre: torch.Tensor, change: torch.Tensor) -> torch.Tensor:
    """``relu(pre + change) - relu(pre)`` by cases, with a rounding error proportional to ``change``.

    >>> relu_change(torch.tensor([1e8, 2.0, -1.0, -1.0]), torch.tensor([1.0, -3.0, 0.5, 3.0])).tolist()
    [1.0, -2.0, 0.0, 2.0]
    """
    return torch.where(pre > 0, torch.maximum(change, -pre), (pre + change).clamp(min=0))


def relu_parts(pre: torch.Tensor, dim: int = 1) -> torch.Tensor:
    """``min(pre, 0)`` and ``-relu(pre)`` side by side along ``dim``: ``relu_change(pre, d) = max(d + first, second)``.

    (``pre > 0``: ``max(d, -pre)``; else ``max(pre + d, 0)``, the cases of :func:`relu_change`.)

    >>> pre, d = torch.tensor([1e8, 2.0, -1.0, -1.0]), torch.tensor([1.0, -3.0, 0.5, 3.0])
    >>> below, neg = relu_parts(pre, dim=0).chunk(2)
    >>> torch.equal(torch.maximum(d + below, neg), relu_change(pre, d))
    True
    """
    return torch.cat([pre.clamp(max=0), -torch.relu(pre)], dim=dim)


def _flat(img: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Row numbers in a channels-last table of (N, size) maps: image b, rows[b, i], cols[b, j] -> (b, i, j)."""
    return (img * (size[0] * size[1]))[:, None, None] + rows[:, :, None] * size[1] + cols[:, None, :]


@dataclass(frozen=True)
class Stage:
    """The change of one convolution's output window (after its ReLU), from the change of the layer below.

    Attributes:
        span: (rows, cols) of the input window (padded coordinates), in which the change below is pasted.
        paste: per axis, (P, prev width) window coordinates the layer below's window lands on.
        valid: per axis, (P, prev width) whether it lands inside the window (and the image).
        conv: the convolution (its bias cancels in a change); None: the pasted window is the result.
        weight: ``conv``'s weight, channels-last (a copy: the model is left as it is).
        pre: :func:`relu_parts` of the unpatched pre-activations of ``conv``'s output, as channels-last
            rows (2 C' columns), or None.
        out_size: (rows, cols) of ``conv``'s output.
        out_rows: (P, width) output rows of the window, per patch row start (empty for the final paste).
        out_cols: (P, width) output columns of the window, per patch column start (empty for the final
            paste).
    """

    span: tuple[int, int]
    paste: tuple[torch.Tensor, torch.Tensor]
    valid: tuple[torch.Tensor, torch.Tensor]
    conv: nn.Conv2d | None
    weight: torch.Tensor | None
    pre: torch.Tensor | None
    out_size: tuple[int, int]
    out_rows: torch.Tensor
    out_cols: torch.Tensor

    def apply(
        self,
        img: torch.Tensor,
        pos: tuple[torch.Tensor, torch.Tensor],
        change: torch.Tensor,
        buffer: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The change (b, C', width rows, width cols) for positions ``pos`` (row, col indices) of images ``img``.

        ``change``: the layer below's window change as (b * prev rows * prev cols, C) channels-last rows.
        ``buffer``: zeros of at least (b * span rows * span cols + 1, C), used for the input windows
        and left zero again (a convolution stage only); default: fresh zeros.
        """
        ri, qi = pos
        b, (span_r, span_c) = len(img), self.span
        n_rows = b * span_r * span_c + 1  # last row: scratch
        if buffer is None or self.conv is None:
            x = change.new_zeros(n_rows, change.shape[1])
        else:
            x = buffer[:n_rows]
        t_r, t_c = self.paste[0][ri], self.paste[1][qi]
        ok = self.valid[0][ri][:, :, None] & self.valid[1][qi][:, None, :]
        base = torch.arange(b, device=img.device)[:, None, None] * (span_r * span_c)
        target = torch.where(ok, base + t_r[:, :, None] * span_c + t_c[:, None, :], b * span_r * span_c)
        x.index_copy_(0, target.reshape(-1), change)  # invalid pastes go to the scratch row
        window = x[:-1].view(b, span_r, span_c, -1).permute(0, 3, 1, 2)  # (b, C, span_r, span_c)
        if self.conv is None or self.weight is None or self.pre is None:
            return window
        dz = F.conv2d(window, self.weight, None, self.conv.stride, 0)  # (b, C', w_r, w_c)
        x.index_fill_(0, target.reshape(-1), 0.0)  # zeros again for the next chunk
        rows, cols = self.out_rows[ri], self.out_cols[qi]
        parts = self.pre.index_select(0, _flat(img, rows, cols, self.out_size).reshape(-1))
        parts = parts.view(b, rows.shape[1], cols.shape[1], -1).permute(0, 3, 1, 2)  # (b, 2 C', w_r, w_c)
        below, neg_act = parts.chunk(2, dim=1)
        return torch.maximum(dz.add_(below), neg_act)  # = relu_change, from the precomputed parts


def stages(
    convs: Sequence[nn.Conv2d], x: torch.Tensor, starts: tuple[torch.Tensor, torch.Tensor], window: int
) -> tuple[list[Stage], torch.Tensor]:
    """The stages that turn a patch at (row start, col start) into the change of the last convolution's output.

    One per convolution, plus a final paste into the full map where the last convolution's window is
    smaller than its output. Also returns the unpatched last activation (N, C, H', W').
    """
    _, _, h, w = x.shape
    plans = [axis_plan(convs, 0, h, starts[0].cpu(), window), axis_plan(convs, 1, w, starts[1].cpu(), window)]
    prev: list[tuple[torch.Tensor, int, int]] = [(starts[0].cpu(), window, h), (starts[1].cpu(), window, w)]
    dev = x.device
    out: list[Stage] = []
    a = x
    for level, conv in enumerate(convs):
        axes = (plans[0][level], plans[1][level])
        pasted = [paste_targets(*prev[d], axes[d]) for d in range(2)]
        z = F.conv2d(a, conv.weight, conv.bias, conv.stride, conv.padding)
        out.append(
            Stage(
                span=(axes[0].span, axes[1].span),
                paste=(pasted[0][0].to(dev), pasted[1][0].to(dev)),
                valid=(pasted[0][1].to(dev), pasted[1][1].to(dev)),
                conv=conv,
                weight=conv.weight.contiguous(memory_format=torch.channels_last),
                pre=channel_rows(relu_parts(z)),
                out_size=(axes[0].n_out, axes[1].n_out),
                out_rows=(axes[0].offset[:, None] + torch.arange(axes[0].width)).to(dev),
                out_cols=(axes[1].offset[:, None] + torch.arange(axes[1].width)).to(dev),
            )
        )
        a = torch.relu(z)
        prev = [(ax.offset, ax.width, ax.n_out) for ax in axes]
    if any(width < n_out for _, width, n_out in prev):  # paste the last window into the full map
        full = [Axis(1, 1, 0, n_out, n_out, n_out, torch.zeros_like(off)) for off, _, n_out in prev]
        pasted = [paste_targets(*prev[d], full[d]) for d in range(2)]
        none = torch.zeros(0, dtype=torch.long, device=dev)
        out.append(
            Stage(
                span=(full[0].span, full[1].span),
                paste=(pasted[0][0].to(dev), pasted[1][0].to(dev)),
                valid=(pasted[0][1].to(dev), pasted[1][1].to(dev)),
                conv=None,
                weight=None,
                pre=None,
                out_size=(full[0].n_out, full[1].n_out),
                out_rows=none,
                out_cols=none,
            )
        )
    return out, a


# long: the signature and the docstring give each of its 8 parameters a line (26 lines); the body is 39
def patched_changes(
    convs: Sequence[nn.Conv2d],
    tail: Sequence[nn.Module],
    heads: Sequence[nn.Linear],
    x: torch.Tensor,
    row_starts: torch.Tensor,
    col_starts: torch.Tensor,
    window: int,
    *,
    chunk: int = CHUNK,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Outputs of every head on the images, and their changes with a black patch at every (row, col) start.

    Args:
        convs: the trunk's convolutions (each followed by a ReLU), from :func:`conv_stack`.
        tail: the trunk's modules after the last convolution's ReLU, from :func:`conv_stack`.
        heads: linear modules applied to the trunk output; their outputs are concatenated.
        x: (N, C, H, W) images.
        row_starts: (R,) first row of each patch position (the patch is cut at the border).
        col_starts: (Q,) first column of each patch position (the patch is cut at the border).
        window: patch side, pixels.
        chunk: patch positions x images per pass.

    Returns the unpatched outputs (N, K) and ``f(patched) - f(x)``, (N, R, Q, K), K the heads' outputs
    in all.
    """
    n, _, h, w = x.shape
    plan, a = stages(convs, x, (row_starts, col_starts), window)
    pre_tail: list[torch.Tensor | None] = []  # the unpatched input of every ReLU of the tail
    for mod in tail:
        pre_tail.append(a if isinstance(mod, nn.ReLU) else None)
        a = mod(a)
    base = torch.cat([head(a) for head in heads], dim=1)
    n_r, n_q = len(row_starts), len(col_starts)
    dev = x.device
    img_all = torch.arange(n, device=dev).repeat_interleave(n_r * n_q)  # every (image, row, col), image-major
    ri_all = torch.arange(n_r, device=dev).repeat_interleave(n_q).repeat(n)
    qi_all = torch.arange(n_q, device=dev).repeat(n * n_r)
    pixels = channel_rows(x)
    span = torch.arange(window, device=dev)
    patch_rows = (row_starts.to(dev)[:, None] + span).clamp(max=h - 1)  # cut pixels: pasted nowhere
    patch_cols = (col_starts.to(dev)[:, None] + span).clamp(max=w - 1)
    width = min(chunk, n * n_r * n_q)
    buffers = [
        x.new_zeros(width * st.span[0] * st.span[1] + 1, st.conv.in_channels) if st.conv else None for st in plan
    ]
    results: list[torch.Tensor] = []
    for start in range(0, n * n_r * n_q, chunk):
        img = img_all[start : start + chunk]
        pos = (ri_all[start : start + chunk], qi_all[start : start + chunk])
        change = -pixels.index_select(0, _flat(img, patch_rows[pos[0]], patch_cols[pos[1]], (h, w)).reshape(-1))
        for stage, buffer in zip(plan, buffers, strict=True):
            y = stage.apply(img, pos, change, buffer)
            change = y.permute(0, 2, 3, 1).reshape(-1, y.shape[1])
        d = y
        for mod, pre in zip(tail, pre_tail, strict=True):
            if isinstance(mod, nn.Linear):
                d = F.linear(d, mod.weight)
            elif isinstance(mod, nn.ReLU):
                assert pre is not None
                d = relu_change(pre[img], d)
            else:
                d = mod(d)  # Flatten
        results.append(torch.cat([F.linear(d, head.weight) for head in heads], dim=1))
    return base, torch.cat(results).view(n, n_r, n_q, -1)


def coverage(size: int, starts: torch.Tensor, window: int, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """(len(starts), size) matrix: 1 where the patch starting at a start covers a pixel (cut at the border).

    >>> coverage(5, torch.tensor([0, 3]), 3).tolist()
    [[1.0, 1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 1.0]]
    """
    idx = torch.arange(size, device=starts.device)
    return ((idx >= starts[:, None]) & (idx < starts[:, None] + window)).to(dtype)


def patch_mean(values: torch.Tensor, row_cover: torch.Tensor, col_cover: torch.Tensor) -> torch.Tensor:
    """Per pixel, the mean of ``values`` over the patches that cover it: (N, R, Q, K) -> (N, K, H, W).

    ``row_cover`` (R, H) and ``col_cover`` (Q, W) from :func:`coverage`; a pixel no patch covers gets
    NaN. Summed in ``row_cover``'s dtype (float64 by default).
    """
    v = values.to(row_cover.dtype)
    total = torch.einsum("rh,nrqk,qw->nkhw", row_cover, v, col_cover.to(row_cover.dtype))
    count = row_cover.sum(0)[:, None] * col_cover.sum(0)[None, :].to(row_cover.dtype)
    return total / count


def patch_starts(size: int, window: int, stride: int) -> torch.Tensor:
    """Captum's patch starts along one axis: 0, stride, ... up to the first that reaches the border.

    >>> patch_starts(10, 4, 3).tolist(), patch_starts(11, 4, 3).tolist()
    ([0, 3, 6], [0, 3, 6, 9])
    """
    return torch.arange(math.ceil((size - window) / stride) + 1) * stride
