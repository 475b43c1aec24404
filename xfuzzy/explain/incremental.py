"""Incremental occlusion of a convolutional stack: recompute only what a black patch can change.

A ``window`` x ``window`` black patch changes a convolution's output only inside a small box (its
receptive-field footprint), and that box only changes a small box of the next convolution, and so
on. For the Table I network (four Conv2D 4x4, stride 2, padding 1) and a 4x4 patch the changed box
is at most 4 x 4 at every level (of 32, 16, 8 and 4 pixels a side), so a patched image needs
about 7 MFLOP instead of the 51 MFLOP of a full forward pass.

For every patch position and every convolution ``l`` this module uses a fixed-size *window* of the
output (the largest changed box over all positions, placed over the position's box and clamped to
the map) and computes it from:

1. the unpatched activation of the layer below (computed once, padded with the convolution's zero
   padding), gathered over the window's receptive field, and
2. the patched values of the layer below's window pasted over it (the black patch itself for the
   first layer); pasted values outside the receptive field are dropped, as they are not needed.

Every value outside a window equals the unpatched one exactly, so the result is the network's output
on the patched image (to float rounding: the same sums, in another order). The gathers and pastes
are single ``index_select`` / ``index_copy_`` calls on channels-last rows, over every patch position
of a chunk at once; the convolutions run on the windows in channels-last layout. The layers after
the convolutions (flatten, dense, heads) run as they are on the patched last activation.

Only trunks made of ``Conv2d`` (zero padding, no dilation, no groups) + ``ReLU`` pairs, followed by
anything else, are supported (:func:`conv_stack`); callers fall back to plain forward passes otherwise.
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


def conv_stack(trunk: nn.Module) -> tuple[list[nn.Conv2d], list[nn.Module]] | None:
    """Split a ``nn.Sequential`` trunk into its leading (Conv2d, ReLU) pairs and the rest, or None.

    None where the trunk is not a Sequential, has no leading convolution, or a convolution has a
    padding mode other than zeros, dilation, groups, or a string padding.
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
    if not convs:
        return None
    return convs, mods[i:]


@dataclass(frozen=True)
class Axis:
    """One layer's geometry along one image axis, for every patch start (rows or columns).

    Attributes:
        kernel, stride, pad: the convolution along this axis.
        n_in, n_out: input and output sizes (unpadded).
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

    def gather(self) -> torch.Tensor:
        """(P, span) rows of the padded input read by each window."""
        return self.offset[:, None] * self.stride + torch.arange(self.span)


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


def padded_rows(activation: torch.Tensor, pad_h: int, pad_w: int) -> torch.Tensor:
    """(N, C, H, W) -> ((N * (H + 2 ph) * (W + 2 pw)) + 1, C) channels-last rows, zero padding, plus one zero row.

    The last row is a scratch row: gathers of padding read zeros, invalid pastes write there.
    """
    x = F.pad(activation, (pad_w, pad_w, pad_h, pad_h))
    rows = x.permute(0, 2, 3, 1).reshape(-1, x.shape[1])
    return torch.cat([rows, rows.new_zeros(1, rows.shape[1])])


@dataclass(frozen=True)
class Stage:
    """One patched window per patch position: gathered from an unpatched table, pasted over, maybe convolved.

    Attributes:
        table: the unpatched activation below, as :func:`padded_rows` (last row: scratch).
        size: (rows, cols) of the padded activation in ``table`` (per image).
        gather: per axis, (P, span) padded coordinates each window reads.
        paste: per axis, (P, prev width) window coordinates the layer below's window lands on.
        valid: per axis, (P, prev width) whether it lands inside the window (and the image).
        conv: the convolution applied to the window (then a ReLU); None: the window is the result.
        weight: ``conv``'s weight, channels-last (a copy: the model is left as it is).
    """

    table: torch.Tensor
    size: tuple[int, int]
    gather: tuple[torch.Tensor, torch.Tensor]
    paste: tuple[torch.Tensor, torch.Tensor]
    valid: tuple[torch.Tensor, torch.Tensor]
    conv: nn.Conv2d | None
    weight: torch.Tensor | None

    def window(self, img: torch.Tensor, pos: tuple[torch.Tensor, torch.Tensor], values: torch.Tensor) -> torch.Tensor:
        """The patched windows (b, C, span rows, span cols) of positions ``pos`` (row, col indices) of images ``img``.

        ``values``: the layer below's patched windows as (b * prev rows * prev cols, C) rows.
        """
        ri, qi = pos
        g_r, g_c = self.gather[0][ri], self.gather[1][qi]  # (b, span_r), (b, span_c)
        b, span_r, span_c = len(img), g_r.shape[1], g_c.shape[1]
        rows, cols = self.size
        flat = (img * (rows * cols))[:, None, None] + g_r[:, :, None] * cols + g_c[:, None, :]
        scratch = flat.new_full((1,), len(self.table) - 1)
        out = self.table.index_select(0, torch.cat([flat.reshape(-1), scratch]))  # (b * span_r * span_c + 1, C)
        t_r, t_c = self.paste[0][ri], self.paste[1][qi]
        ok = self.valid[0][ri][:, :, None] & self.valid[1][qi][:, None, :]
        base = torch.arange(b, device=img.device)[:, None, None] * (span_r * span_c)
        target = torch.where(ok, base + t_r[:, :, None] * span_c + t_c[:, None, :], b * span_r * span_c)
        out.index_copy_(0, target.reshape(-1), values)  # invalid pastes go to the scratch row
        return out[:-1].view(b, span_r, span_c, -1).permute(0, 3, 1, 2)

    def apply(self, img: torch.Tensor, pos: tuple[torch.Tensor, torch.Tensor], values: torch.Tensor) -> torch.Tensor:
        """The stage's output (b, C', rows, cols) for positions ``pos`` of images ``img``."""
        x = self.window(img, pos, values)
        if self.conv is None or self.weight is None:
            return x
        return torch.relu_(F.conv2d(x, self.weight, self.conv.bias, self.conv.stride, 0))


def stages(
    convs: Sequence[nn.Conv2d], x: torch.Tensor, starts: tuple[torch.Tensor, torch.Tensor], window: int
) -> list[Stage]:
    """The stages that turn a patch at (row start, col start) into the last convolution's full patched output.

    One per convolution, plus a final paste into the full map where the last convolution's window is
    smaller than its output.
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
        out.append(
            Stage(
                table=padded_rows(a, axes[0].pad, axes[1].pad),
                size=(axes[0].n_in + 2 * axes[0].pad, axes[1].n_in + 2 * axes[1].pad),
                gather=(axes[0].gather().to(dev), axes[1].gather().to(dev)),
                paste=(pasted[0][0].to(dev), pasted[1][0].to(dev)),
                valid=(pasted[0][1].to(dev), pasted[1][1].to(dev)),
                conv=conv,
                weight=conv.weight.contiguous(memory_format=torch.channels_last),
            )
        )
        a = torch.relu(F.conv2d(a, conv.weight, conv.bias, conv.stride, conv.padding))
        prev = [(ax.offset, ax.width, ax.n_out) for ax in axes]
    if any(width < n_out for _, width, n_out in prev):  # paste the last window into the full map
        full = [Axis(1, 1, 0, n_out, n_out, n_out, torch.zeros_like(off)) for off, _, n_out in prev]
        axes = (full[0], full[1])
        pasted = [paste_targets(*prev[d], axes[d]) for d in range(2)]
        out.append(
            Stage(
                table=padded_rows(a, 0, 0),
                size=(axes[0].n_out, axes[1].n_out),
                gather=(axes[0].gather().to(dev), axes[1].gather().to(dev)),
                paste=(pasted[0][0].to(dev), pasted[1][0].to(dev)),
                valid=(pasted[0][1].to(dev), pasted[1][1].to(dev)),
                conv=None,
                weight=None,
            )
        )
    return out


def patched_outputs(
    convs: Sequence[nn.Conv2d],
    tail: Sequence[nn.Module],
    heads: Sequence[nn.Module],
    x: torch.Tensor,
    row_starts: torch.Tensor,
    col_starts: torch.Tensor,
    window: int,
    *,
    chunk: int = CHUNK,
) -> torch.Tensor:
    """Outputs of every head for every image with a black patch at every (row, col) start.

    Arguments:
        convs: the leading convolutions (each followed by a ReLU), e.g. from :func:`conv_stack`.
        tail: the trunk's modules after the last (Conv2d, ReLU) pair.
        heads: modules applied to the trunk output; their outputs are concatenated.
        x: (N, C, H, W) images.
        row_starts, col_starts: (R,), (Q,) patch starts (the patch is cut at the border).
        window: patch side, pixels.
        chunk: patch positions x images per pass.

    Returns (N, R, Q, sum of head outputs).
    """
    n, c = x.shape[:2]
    plan = stages(convs, x, (row_starts, col_starts), window)
    n_r, n_q = len(row_starts), len(col_starts)
    dev = x.device
    img_all = torch.arange(n, device=dev).repeat_interleave(n_r * n_q)  # every (image, row, col), image-major
    ri_all = torch.arange(n_r, device=dev).repeat_interleave(n_q).repeat(n)
    qi_all = torch.arange(n_q, device=dev).repeat(n * n_r)
    results: list[torch.Tensor] = []
    for start in range(0, n * n_r * n_q, chunk):
        img = img_all[start : start + chunk]
        pos = (ri_all[start : start + chunk], qi_all[start : start + chunk])
        values = x.new_zeros(len(img) * window * window, c)  # the black patch
        for stage in plan:
            y = stage.apply(img, pos, values)
            values = y.permute(0, 2, 3, 1).reshape(-1, y.shape[1])
        r = y
        for mod in tail:
            r = mod(r)
        results.append(torch.cat([head(r) for head in heads], dim=1))
    return torch.cat(results).view(n, n_r, n_q, -1)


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
