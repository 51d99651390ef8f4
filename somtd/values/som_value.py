"""SOM value map (paper section 4): a Kohonen map whose neurons carry one output weight each, the state value.

Readouts (``agent.som.readout``):

- ``winner`` (the paper): V(s) is the output weight of the winner neuron (eq. 1). V is then constant over each
  neuron's Voronoi cell, so a greedy look-ahead sees no gradient between states mapped to the same neuron.
- ``soft``: V(s) = sum_i g_i(s) v_i with g a normalised Gaussian of the input-space distances to the
  prototypes, width ``soft_width`` times the mean spacing of grid-adjacent prototypes (measured once after
  pre-classification). The output-weight update is weighted the same way: the kernel is g_i / max_j g_j, so
  the nearest prototype moves by eta2, exactly as the winner does under eq. 7.

Updates, for a batch of visited states x_m with targets y_m (m over the E envs of one agent):

- output weights (eq. 7): v_i += eta2 * sum_m k_mi (y_m - v_i) / max(1, sum_m k_mi), with k the grid
  neighbourhood h_ci (winner readout) or the soft kernel;
- optional refinement of the prototypes at visited states (eq. 3 with the online sigma and eta; the paper's
  Khepera values are sigma = 0.1, eta = 0.3) through the same normalised rule.

With one env per agent both are exactly the paper's sequential rules.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit

from somtd.som import (
    _winner_wide,
    grid_coords,
    grid_sq_dists,
    kernels,
    mean_neighbour_spacing,
    neighbourhood,
    row_argmin,
    sq_distances,
    winners,
)
from somtd.som.distance import _kernel_ok, sq_norms, x_operand
from somtd.som.sparse_update import sparse_refine
from somtd.som.update import _H_TINY, _LOG_H_TINY  # weights below 1e-30 are 0 (no subnormal floats)
from somtd.values._rows import (
    _miss_rows_kernel,
    _pad_rows_kernel,
    _put_rows_kernel,
    _take_rows_kernel,
)
from somtd.values.base import normalised_update

READOUTS = ("winner", "soft")
_MIN_BUCKET = 8
"""Fewest rows of a batch whose soft features ``features_known`` recomputes (see ``reusable_features``)."""


@njit(cache=True, nogil=True)
def _soft_logits_kernel(d2: np.ndarray, bits: np.ndarray, coef: np.ndarray, log_tiny: np.float32) -> None:
    """``_soft_weights_``' logits in place, a row at a time: max(d2, 0) * coef - row max, or -inf.

    ``bits`` is ``d2`` [A, M, N] viewed as int32. Per row first its clamped minimum max(min(d2), 0) =
    min(max(d2, 0)) (torch's ``amin`` then the clamp: exact in any order) as an integer minimum (non-negative
    floats order like their bit patterns), then one elementwise pass while the row is in cache (both loops
    vectorise; a NaN in the row makes it all NaN, as ``amin``'s NaN did). float32 throughout and each step
    torch's: ``sq_distances``' clamp at 0 (NaN kept; idempotent on clamped input), the float32 product, the row
    max of the products, which is max(dmin, 0) * coef[a] exactly (coef < 0 and rounding is monotone, so the
    largest product is the smallest distance's), the float32 difference and ``threshold_``'s <= test. So the
    floats are those of the torch ops (up to the sign of a zero logit, which the softmax's exp erases).
    """
    ninf = np.float32(-np.inf)
    zero = np.float32(0.0)
    fbits = np.empty(1, dtype=np.int32)
    fview = fbits.view(np.float32)
    for a in range(d2.shape[0]):
        c = coef[a]
        for m in range(d2.shape[1]):
            brow = bits[a, m]
            lo = np.int32(0x7F800000)  # +inf: the minimum of an all-inf row
            for i in range(brow.shape[0]):
                lo = min(lo, max(brow[i], np.int32(0)))  # a negative float's bits are negative: clamped to +0
            fbits[0] = lo
            mx = fview[0] * c
            row = d2[a, m]
            nan = False
            for i in range(row.shape[0]):
                z = row[i]
                nan |= z != z
                if z < zero:
                    z = zero
                z = z * c - mx
                row[i] = ninf if z <= log_tiny else z
            if nan:  # amin's NaN makes the whole row NaN
                row[:] = np.float32(np.nan)


_INPLACE_SOFTMAX_MAX_N = 20_000
"""Largest N for which the CPU soft readout runs torch's softmax in place (``out=`` its input): torch's row-wise
CPU kernel reads each row's inputs before it writes them, so the floats equal the allocating call's (checked for
every N up to 300 and a few up to this bound in the tests); it saves a fresh [A, M, N] buffer per call."""

_XA_MAX_D = 4
"""Largest D whose ``(x * x).sum(-1)`` torch adds up left to right (checked against torch in the tests), so that
``_x_operand_kernel`` gives its floats; larger D keep the torch ops."""


@njit(cache=True, nogil=True)
def _x_operand_kernel(x: np.ndarray, out: np.ndarray) -> None:
    """``features``' input operand [x, 1, ||x||^2] [A, M, D+2] of x [A, M, D] (float32, the squares added in order)."""
    d_n = x.shape[2]
    one = np.float32(1.0)
    for a in range(x.shape[0]):
        for m in range(x.shape[1]):
            sq = x[a, m, 0] * x[a, m, 0]
            out[a, m, 0] = x[a, m, 0]
            for d in range(1, d_n):
                v = x[a, m, d]
                out[a, m, d] = v
                sq = sq + v * v
            out[a, m, d_n] = one
            out[a, m, d_n + 1] = sq


@njit(cache=True, nogil=True)
def _dv_kernel(eta2: np.ndarray, num: np.ndarray, den: np.ndarray) -> None:
    """``update_from``'s increment eta2 * num / den.clamp_min(1) in place in ``num`` [A, N, 1], float32 in order."""
    one = np.float32(1.0)
    for a in range(num.shape[0]):
        e2 = eta2[a]
        for n in range(num.shape[1]):
            d = den[a, n]
            if d < one:  # clamp_min: NaN stays NaN
                d = one
            num[a, n, 0] = (e2 * num[a, n, 0]) / d


def _all_f32(*ts: torch.Tensor) -> bool:
    """Whether the tensors are contiguous float32 CPU tensors (numpy views of them alias their memory)."""
    return all(t.dtype == torch.float32 and t.device.type == "cpu" and t.is_contiguous() for t in ts)


def _bits(x: torch.Tensor) -> np.ndarray:
    """A float32 CPU tensor's contiguous bits as an int32 array (a view where already contiguous)."""
    return x.contiguous().numpy().view(np.int32)


def _bucket(p: int) -> int:
    """Rows of the padded batch that recomputes ``p`` rows: the next power of two >= p, at least 8."""
    return max(_MIN_BUCKET, 1 << max(0, p - 1).bit_length())


class SomMapBase:
    """What the SOM value maps share.

    Prototypes ``w`` [A, N, D], output weights ``v`` [A, N], the grid, the online neighbourhood tables and the soft
    readout's width. ``SomValueMap`` (state values) and ``somtd.values.qsom.QSomMap`` (action values) add the readout
    and the update.
    """

    def __init__(
        self,
        weights: torch.Tensor,
        rows: int,
        cols: int,
        *,
        value_init: torch.Tensor,
        sigma: torch.Tensor,
        eta: torch.Tensor,
        eta2: torch.Tensor,
        refine: bool = True,
        readout: str = "soft",
        soft_width: torch.Tensor | None = None,
        neighbourhood_name: str = "gaussian",
    ) -> None:
        """Map of A agents from pre-classified ``weights`` [A, N, D] on a ``rows`` x ``cols`` grid.

        ``value_init``, ``sigma``, ``eta``, ``eta2`` and ``soft_width`` are [A] tensors (per-agent
        hyperparameters); ``refine`` turns on the online prototype refinement (eq. 3).
        """
        if readout not in READOUTS:
            raise ValueError(f"unknown readout {readout!r}; expected one of {', '.join(READOUTS)}")
        self.w = weights.to(torch.float32).clone()  # [A, N, D]
        self.num_agents, n, _ = self.w.shape  # A, N
        if n != rows * cols:
            raise ValueError(f"weights have {n} neurons but the grid is {rows}x{cols}")
        self.rows, self.cols = rows, cols
        dev = self.w.device
        self.coords = grid_coords(rows, cols, device=dev)  # [N, 2]
        self.grid_d2 = grid_sq_dists(self.coords)  # [N, N]
        self.v = value_init.to(self.w).view(-1, 1).repeat(1, n)  # [A, N]
        self.sigma = sigma.to(self.w)  # [A]
        self.eta = eta.to(self.w)  # [A]
        self.eta2 = eta2.to(self.w)  # [A]
        self.refine = refine
        self.readout = readout
        self.neighbourhood_name = neighbourhood_name
        # h[c, i] for every winner c, one table per distinct online sigma ([U, N, N], U is 1 unless sigma is
        # swept): the update gathers rows instead of an exp over [A, M, N] every step
        uniq, self._h_idx = torch.unique(self.sigma, return_inverse=True)  # [U], [A]
        every = torch.arange(n, device=dev).expand(uniq.shape[0], n)  # [U, N]
        h_tab = neighbourhood(neighbourhood_name, self.grid_d2, every, uniq)  # [U, N, N]
        self._h_tab = h_tab.masked_fill(h_tab.abs() < _H_TINY, 0.0)  # [U, N, N]
        width = soft_width if soft_width is not None else torch.ones(self.num_agents)  # [A]
        spacing = mean_neighbour_spacing(self.w, self.coords)  # [A]
        self.tau = (width.to(self.w) * spacing).clamp_min(1e-6)  # [A]
        self._reuse_probe: dict[tuple[int, int, int], bool] = {}  # (E, K, threads) -> ``reusable_features``
        self._w_side: tuple[tuple[int, int], torch.Tensor] | None = None  # ``features``' prototype operand
        self._coef: tuple[torch.Tensor, int, torch.Tensor] | None = None  # (tau, its version, the logits' scale)
        # ``winner_index``' operands: (w itself, its version), the padded codebook, ||w||^2
        self._win_side: tuple[tuple[torch.Tensor, int], np.ndarray, np.ndarray] | None = None

    # -- winner search ---------------------------------------------------------------------------------------
    def winner_kernel(self) -> bool:
        """Whether ``winner_index`` runs the fused CPU kernel (``distance.winners``' own rule: CPU, D <= 16).

        A row's winner is then a function of that row alone, whatever the batch it is searched in.
        """
        return _kernel_ok(self.w, self.w)

    def winner_index(self, obs: torch.Tensor) -> torch.Tensor:
        """``winners(obs, w)[0]`` [A, M] long of obs [A, M, D]: the same indices, the call's fixed costs kept.

        On the fused kernel's path the prototype operands (||w||^2 by ``sq_norms``, the padded or transposed
        codebook ``winners`` builds) are kept while ``w`` is unchanged (the same tensor, its version), and the winning
        distances ``winners`` adds up (unused by a readout) are not computed. Elsewhere it is ``winners``.
        """
        if obs.device.type != "cpu" or obs.dtype != self.w.dtype or not self.winner_kernel() or obs.shape[1] == 0:
            return winners(obs, self.w)[0]  # [A, M]
        return torch.from_numpy(self._winner_index_np(obs.contiguous().numpy()))  # [A, M]

    def _winner_index_np(self, x: np.ndarray) -> np.ndarray:
        """``winner_index`` on the kernel's path: x [A, M, D] C-contiguous in w's dtype -> winners [A, M] int64."""
        side = self._win_side
        if side is None or side[0][0] is not self.w or side[0][1] != self.w._version:  # w kept: no address reuse
            w = self.w
            a, n, d = w.shape  # A, N, D
            w_sq = sq_norms(w).contiguous().numpy()  # [A, N]: winners' ||w||^2
            dp = kernels.padded_dim(d)
            if _winner_wide.AVAILABLE:  # the codebook [A, N, DP] read in place (zero-padded where D < DP)
                wp = w.contiguous().numpy() if d == dp else np.zeros((a, n, dp), dtype=w_sq.dtype)  # [A, N, DP]
                if d != dp:
                    wp[..., :d] = w.numpy()  # [A, N, :D] of [A, N, DP]
            else:  # the unrolled kernels' transposed codebook [A, DP, N]
                wp = np.zeros((a, dp, n), dtype=w_sq.dtype)  # [A, DP, N]
                wp[:, :d] = w.numpy().transpose(0, 2, 1)  # [A, :D, N] of [A, DP, N]
            side = self._win_side = ((w, w._version), wp, w_sq)
        if _winner_wide.AVAILABLE:
            return _winner_wide.winner_search(x, side[1], side[2])[0]  # [A, M]
        return kernels.winner_search(x, side[1], side[2])[0]  # [A, M]

    # -- readout ---------------------------------------------------------------------------------------------
    def _soft_logits(self, d2: torch.Tensor) -> torch.Tensor:
        """Logits shifted so each row's max is 0, entries below log(1e-30) sent to -inf.

        The softmax then never makes subnormal weights, and no weight >= 1e-30 changes.
        """
        z = d2 * (-0.5 / self.tau.view(-1, 1, 1) ** 2)  # [A, M, N]
        z -= z.amax(dim=-1, keepdim=True)  # [A, M, N]
        return torch.nn.functional.threshold_(z, _LOG_H_TINY, -math.inf)  # [A, M, N]

    def _soft_weights_(self, d2: torch.Tensor, clamp: bool = False) -> torch.Tensor:
        """Soft readout weights (softmax of ``_soft_logits``) [A, M, N], computed in place in ``d2`` [A, M, N].

        The same floats as ``softmax(_soft_logits(d2))``, without the [A, M, N] temporary (``d2`` is consumed; on
        CPU the result is ``d2`` itself, the softmax run in place).
        ``clamp``: ``d2`` is ``sq_distances`` before its clamp at 0, which the CPU kernel applies (its only path).
        """
        kept = self._coef
        if kept is None or kept[0] is not self.tau or kept[1] != self.tau._version:  # kept while tau is unchanged
            kept = self._coef = (self.tau, self.tau._version, -0.5 / self.tau.view(-1, 1, 1) ** 2)  # [A, 1, 1]
        coef = kept[2]  # [A, 1, 1]: the same floats as computing it anew
        if d2.device.type == "cpu" and d2.dtype == torch.float32 and d2.is_contiguous() and d2.shape[2] > 0:
            # CPU: the clamp, the scaling, the shift by the row max and the threshold in one pass (the same floats)
            d2_np = d2.numpy()
            _soft_logits_kernel(d2_np, d2_np.view(np.int32), coef.reshape(-1).numpy(), np.float32(_LOG_H_TINY))
            if d2.shape[2] <= _INPLACE_SOFTMAX_MAX_N:
                return torch.softmax(d2, dim=-1, out=d2)  # [A, M, N]: in place, the same floats (tested)
            return torch.softmax(d2, dim=-1)  # [A, M, N]
        if clamp:
            d2.clamp_(min=0.0)  # [A, M, N]
        z = d2.mul_(coef)  # [A, M, N]
        z -= z.amax(dim=-1, keepdim=True)  # [A, M, N]
        torch.nn.functional.threshold_(z, _LOG_H_TINY, -math.inf)  # [A, M, N]
        return torch.softmax(z, dim=-1)  # [A, M, N]

    def _h_rows(self, c: torch.Tensor) -> torch.Tensor:
        """Neighbourhood rows h[a, m] = ``_h_tab[_h_idx[a], c[a, m]]`` [A, M, N] of winners ``c`` [A, M].

        One ``index_select`` on the flattened table (a plain copy, the same floats as advanced indexing, which
        costs several times more on CPU).
        """
        u, n, _ = self._h_tab.shape  # U, N
        rows = (c if u == 1 else c + self._h_idx.view(-1, 1) * n).reshape(-1)  # [A*M]
        return self._h_tab.view(u * n, n).index_select(0, rows).view(*c.shape, n)  # [A, M, N]


class SomValueMap(SomMapBase):
    """A SOM value function for A agents: prototypes ``w`` [A, N, D] and output weights ``v`` [A, N]."""

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """V(s) for obs [A, M, D]; returns [A, M]."""
        return self.value_from(self.features(obs))  # [A, M]

    # -- features: what V(s) and its update need from the prototypes ---------------------------------------------
    def static_features(self) -> bool:
        """Whether ``features`` of a state stay valid across updates (the prototypes never move: no refinement).

        Then a caller may evaluate many states' features in one batch and reuse them (planning does).
        """
        return not self.refine

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """The readout's dependence on the prototypes: winner indices [A, M] long, or soft weights [A, M, N].

        Winner readout: the winner (blocked search: ~3x faster than distances + argmin). Soft readout: the
        normalised Gaussian g of the input-space distances.
        """
        if self.readout == "winner":
            return self.winner_index(obs)  # [A, M]
        if obs.device.type != "cpu" or obs.dtype != torch.float32:
            return self._soft_weights_(sq_distances(obs, self.w))  # [A, M, N]
        # sq_distances' operands and matmul, the prototype side kept while w is unchanged, its clamp at 0 done
        # by the fused logits kernel
        key = (self.w.data_ptr(), self.w._version)
        if self._w_side is None or self._w_side[0] != key:
            w = self.w
            wa = torch.cat((-2.0 * w, sq_norms(w).unsqueeze(-1).to(w.dtype), w.new_ones((*w.shape[:-1], 1))), dim=-1)
            self._w_side = (key, wa.transpose(1, 2))  # [A, D+2, N]
        a, m, d = obs.shape  # A, M, D
        if 1 <= d <= _XA_MAX_D and m > 0:
            xa_np = np.empty((a, m, d + 2), dtype=np.float32)  # [A, M, D+2]
            _x_operand_kernel(obs.contiguous().numpy(), xa_np)
            xa = torch.from_numpy(xa_np)  # [A, M, D+2]: the torch ops' floats
        else:
            xa = torch.cat((x_operand(obs), (obs * obs).sum(-1, keepdim=True)), dim=-1)  # [A, M, D+2]
        return self._soft_weights_(torch.bmm(xa, self._w_side[1]), clamp=True)  # [A, M, N]

    def reusable_features(self, e: int, k: int) -> bool:
        """Whether features of E states can be taken from the look-ahead's E*K rows bit for bit.

        Winner readout: wherever the fused winner kernel serves (CPU, float32, D <= 16), with or without
        refinement (the learner takes them only while ``w`` keeps the version it had at the look-ahead).
        A row of ``features`` (and of ``value_from``) is a function of that row alone (row-wise softmax),
        except that ``bmm`` picks its kernel by shape: on CPU a batch of one row (a matrix-vector kernel) or of
        fewer than ~400 / ((D + 2) N) rows (torch's own loop) rounds differently from the BLAS kernel of larger
        batches, by 1-2 ulp. So soft reuse is on only without refinement on CPU, and only if a
        probe (once per E, K and torch thread count) finds the rows of an [A, E*K] batch, of an [A, E] batch and
        of every padded batch ``features_known`` recomputes (``_bucket`` rows, 8 to the next power of two >= E)
        the same floats, and the values ``value_from`` reads from E rows the same as from the E*K rows.
        """
        if self.readout == "winner":
            # a row's winner is its own in any batch (the learner checks w's version across an update)
            return self.w.dtype == torch.float32 and self.winner_kernel()
        if self.readout != "soft" or self.refine or self.w.device.type != "cpu" or e < _MIN_BUCKET:
            return False
        key = (e, k, torch.get_num_threads())  # BLAS may pick its kernels by the thread count too
        if key not in self._reuse_probe:
            self._reuse_probe[key] = self._probe_row_invariance(e, k)
        return self._reuse_probe[key]

    def _probe_row_invariance(self, e: int, k: int) -> bool:
        """``reusable_features``' probe: random observations in [0, 1]^D through every batch shape it uses."""
        a, _, d = self.w.shape  # A, N, D
        gen = torch.Generator().manual_seed(0)
        x = torch.rand(a, e * k, d, generator=gen)  # [A, E*K, D]
        full = self.features(x.clone())  # [A, E*K, N]
        if not torch.equal(self.features(x[:, :e].clone()), full[:, :e]):
            return False
        v = torch.randn(a, full.shape[2], 1, generator=gen)  # [A, N, 1]
        rows = torch.randint(0, e * k, (a, e), generator=gen)  # [A, E]
        sub = full.gather(1, rows.unsqueeze(-1).expand(a, e, full.shape[2]))  # [A, E, N]
        if not torch.equal(torch.bmm(sub, v), torch.bmm(full, v).gather(1, rows.unsqueeze(-1))):
            return False  # value_from of E rows must equal the look-ahead's value_from of E*K rows
        p = _MIN_BUCKET
        while p < 2 * e:  # every bucket up to the next power of two >= E
            idx = torch.randint(0, e * k, (a, p), generator=gen)  # [A, P]
            sub = self.features(x.gather(1, idx.unsqueeze(-1).expand(a, p, d)))  # [A, P, N]
            if not torch.equal(sub, full.gather(1, idx.unsqueeze(-1).expand(a, p, full.shape[2]))):
                return False
            p *= 2
        return True

    def features_known(
        self, obs: torch.Tensor, known_obs: torch.Tensor, known_feat: torch.Tensor
    ) -> tuple[torch.Tensor, bool]:
        """``features(obs)`` [A, M, N] of obs [A, M, D], reusing ``known_feat`` [A, M, N] of ``known_obs``.

        ``known_feat`` holds soft weights already computed for ``known_obs`` [A, M, D]; a row is taken from it
        where the observation rows are equal bit for bit. The other rows are computed in one padded batch of
        ``_bucket`` rows per agent and written into ``known_feat`` (consumed). Bit for bit ``features(obs)``
        where ``reusable_features`` holds for these shapes (which needs CPU); the flag says whether every row
        was known.
        """
        miss = np.empty(obs.shape[:2], dtype=np.bool_)  # [A, M]
        n = _miss_rows_kernel(_bits(obs), _bits(known_obs), miss)
        if n:
            self._fill_missing(obs, known_feat.unsqueeze(-1) if known_feat.dim() == 2 else known_feat, miss)
        return known_feat, n == 0

    def features_taken(
        self, obs: torch.Tensor, chosen_obs: torch.Tensor, feat: torch.Tensor, v: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, bool]:
        """``features(obs)`` [A, E, N], V [A, E] and whether every row was known, from a look-ahead's features.

        ``feat`` [A, E*K, N] and ``v`` [A, E*K] are the look-ahead's features and values of every successor,
        ``actions`` [A, E] the chosen ones, ``chosen_obs`` [A, E, D] their observations. Where ``obs`` equals the
        chosen successor bit for bit its row is taken (V included); the other rows are computed as in
        ``features_known`` (their V entries are then unset: the caller recomputes V). CPU only (as the reuse).
        """
        if not (obs.dtype == chosen_obs.dtype == torch.float32):  # the row compare reads float32 bits only
            f_obs = self.features(obs)  # [A, E, N] or [A, E]: nothing taken
            return f_obs, self.value_from(f_obs), False
        a, e = obs.shape[0], obs.shape[1]  # A, E
        win = feat.dim() == 2  # winner readout: indices [A, E*K], taken as rows of one entry
        src = feat.unsqueeze(-1) if win else feat  # [A, E*K, N] (N = 1: winners)
        out = np.empty((a, e, src.shape[2]), dtype=np.int64 if win else np.float32)  # [A, E, N]
        out_v = np.empty((a, e), dtype=np.float32)  # [A, E]
        miss = np.empty((a, e), dtype=np.bool_)  # [A, E]
        k = feat.shape[1] // e  # K
        act = actions.numpy() if actions.dtype == torch.int64 else actions.to(torch.int64).numpy()  # [A, E]
        bits = (_bits(obs), _bits(chosen_obs))  # [A, E, D] each, int32 views
        n = _take_rows_kernel(*bits, src.numpy(), v.numpy(), act, k, out, out_v, miss)  # int: rows missed
        f_obs = torch.from_numpy(out)  # [A, E, N]
        if n:
            self._fill_missing(obs, f_obs, miss)
        return (f_obs.squeeze(-1) if win else f_obs), torch.from_numpy(out_v), n == 0

    def winners_taken(
        self, obs: torch.Tensor, chosen_obs: torch.Tensor, feat: torch.Tensor, v: torch.Tensor, actions: torch.Tensor,
        prev_obs: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, bool, torch.Tensor]:  # fmt: skip
        """``features_taken`` of the winner readout, plus the winners [A, E] of ``prev_obs`` [A, E, D], one search.

        The winners of ``prev_obs`` and of the rows of ``obs`` that differ from the chosen successors are searched
        in one kernel call (a row's winner does not depend on its batch; needs ``reusable_features``: CPU
        float32). Returns (winners of obs [A, E], V there [A, E] (unset where not known), whether every row was
        known, winners of prev_obs). numpy between the kernels: the same indices as ``winner_index``.
        """
        if not (obs.dtype == prev_obs.dtype == chosen_obs.dtype == self.w.dtype == torch.float32):
            c_obs = self.winner_index(obs)  # [A, E]: nothing taken (rows of other dtypes are not compared)
            return c_obs, self.value_from(c_obs), False, self.winner_index(prev_obs)
        a, e, d = obs.shape  # A, E, D
        x, px = obs.contiguous().numpy(), prev_obs.contiguous().numpy()  # [A, E, D] each
        out = np.empty((a, e, 1), dtype=np.int64)  # [A, E, 1]
        out_v = np.empty((a, e), dtype=np.float32)  # [A, E]
        miss = np.empty((a, e), dtype=np.bool_)  # [A, E]
        act = actions.numpy() if actions.dtype == torch.int64 else actions.to(torch.int64).numpy()  # [A, E]
        bits = (x.view(np.int32), _bits(chosen_obs))  # [A, E, D] each
        src = feat.numpy()[..., None]  # [A, E*K, 1]
        n = _take_rows_kernel(*bits, src, v.numpy(), act, feat.shape[1] // e, out, out_v, miss)  # int: rows missed
        if n == 0:
            c_prev = self._winner_index_np(px)  # [A, E]
        else:
            rows = np.zeros((a, int(miss.sum(axis=1).max())), dtype=np.int64)  # [A, P]: missing rows, padded with 0
            _pad_rows_kernel(miss, rows)
            batch = np.concatenate((px, np.take_along_axis(x, rows[..., None], axis=1)), axis=1)  # [A, E+P, D]
            c_all = self._winner_index_np(batch)  # [A, E+P]
            _put_rows_kernel(np.ascontiguousarray(c_all[:, e:, None]), rows, miss, out)  # [A, rows, 1] into [A, E, 1]
            c_prev = np.ascontiguousarray(c_all[:, :e])  # [A, E]
        return torch.from_numpy(out).view(a, e), torch.from_numpy(out_v), n == 0, torch.from_numpy(c_prev)

    def _fill_missing(self, obs: torch.Tensor, feat: torch.Tensor, miss: np.ndarray) -> None:
        """Compute ``features`` of the rows ``miss`` [A, M] of obs [A, M, D] into ``feat`` [A, M, N].

        One padded batch of ``_bucket`` rows per agent (the padding computes row 0), so the batch shapes are the
        ones ``reusable_features`` probed.
        """
        a, _, d = obs.shape  # A, M, D
        p = _bucket(int(miss.sum(axis=1).max()))
        rows = np.zeros((a, p), dtype=np.int64)  # [A, P]
        _pad_rows_kernel(miss, rows)
        idx = torch.from_numpy(rows)  # [A, P]
        sub = self.features(obs.gather(1, idx.unsqueeze(-1).expand(a, p, d)))  # [A, P, N] ([A, P]: winners)
        _put_rows_kernel((sub.unsqueeze(-1) if sub.dim() == 2 else sub).numpy(), rows, miss, feat.numpy())

    def value_from(self, feat: torch.Tensor) -> torch.Tensor:
        """V [A, M] from ``features`` (with the current output weights)."""
        if self.readout == "winner":
            return torch.gather(self.v, 1, feat)  # [A, M]
        return torch.bmm(feat, self.v.unsqueeze(-1)).squeeze(-1)  # [A, M]

    def update_from(
        self, feat: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, before: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Eq. 7 for states given by their ``features``, toward ``target`` [A, M] where ``mask`` [A, M].

        Only without refinement (``static_features``): the prototypes do not move. Returns the TD error before
        the update [A, M] (0 where masked out); the same arithmetic as ``update``. ``before`` [A, M] may pass
        ``value_from(feat)`` already evaluated with the current output weights (planning has it): the same
        floats wherever ``mask`` holds (a row of ``feat * mask`` is the row of ``feat`` there, and each row of a
        batched product depends on its own row only), and masked-out rows contribute exact zeros either way.
        """
        every = self.w.device.type == "cpu" and bool(mask.all())  # then x * m is x: skip the [A, M, N] product
        if every and self.readout == "soft" and _all_f32(feat, target, self.eta2):
            if before is None:
                before = torch.bmm(feat, self.v.unsqueeze(-1)).squeeze(-1)  # [A, M]
            err = (target - before).unsqueeze(-1)  # [A, M, 1]: also the TD error returned (every row active)
            num = torch.bmm(feat.transpose(1, 2), err)  # [A, N, 1]
            # eta2 * num / max(1, sum_m g) elementwise in numba: the torch ops' float32 arithmetic
            _dv_kernel(self.eta2.numpy(), num.numpy(), feat.sum(dim=1).numpy())
            self.v += num.squeeze(-1)  # [A, N] (in torch: v's version moves, as the feature reuse checks)
            return err.squeeze(-1)  # [A, M]
        m = mask.to(self.w.dtype).unsqueeze(-1)  # [A, M, 1]
        if self.readout == "winner":
            h = self._h_rows(feat) if every else self._h_rows(feat).mul_(m)  # [A, M, N] (h * 1 is h)
            if before is None:
                before = torch.gather(self.v, 1, feat)  # [A, M]
            self.v += normalised_update(h, target.unsqueeze(-1), self.v.unsqueeze(-1), self.eta2).squeeze(-1)  # [A, N]
            return torch.where(mask, target - before, torch.zeros_like(before))  # [A, M]
        g = feat if every else feat * m  # [A, M, N]
        if before is None:
            before = torch.bmm(g, self.v.unsqueeze(-1)).squeeze(-1)  # [A, M]
        err = (target - before).unsqueeze(-1)  # [A, M, 1]
        if not every:
            err = err * m  # [A, M, 1]
        den = g.sum(dim=1).unsqueeze(-1).clamp_min(1.0)  # [A, N, 1]
        dv = self.eta2.view(-1, 1, 1) * torch.bmm(g.transpose(1, 2), err) / den  # [A, N, 1]
        self.v += dv.squeeze(-1)  # [A, N]
        return torch.where(mask, target - before, torch.zeros_like(before))  # [A, M]

    # -- learning --------------------------------------------------------------------------------------------
    def update(
        self, obs: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, feat: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Move V(obs) toward ``target`` [A, M] where ``mask`` [A, M] (eq.

        7, optional eq. 3 refinement); returns the TD error before the update [A, M] (0 where masked out).
        ``feat`` may pass ``features(obs)`` already evaluated with the current prototypes (not used by the soft
        readout's refinement, which needs the distances).
        """
        if not self.refine:
            return self.update_from(self.features(obs) if feat is None else feat, target, mask)  # [A, M]
        d2 = sq_distances(obs, self.w) if self.readout == "soft" else None  # [A, M, N]
        if d2 is not None:
            c = row_argmin(d2)  # [A, M]
        else:
            c = self.winner_index(obs) if feat is None else feat  # [A, M]
        every = self.w.device.type == "cpu" and bool(mask.all())  # then h * m is h: skip the [A, M, N] product
        m = None if every and d2 is None else mask.to(self.w.dtype).unsqueeze(-1)  # [A, M, 1]
        if self.readout == "winner":
            before = torch.gather(self.v, 1, c)  # [A, M]
            # eq. 3 first (eq. 7 reads neither w nor x: the same floats), while w and x are still in cache
            sparse = self._sparse_refine(obs, c, mask)
            h = self._h_rows(c) if every else self._h_rows(c).mul_(m)  # [A, M, N]
            # eq. 7: each neuron moves toward the target by its neighbourhood weight
            self.v += normalised_update(h, target.unsqueeze(-1), self.v.unsqueeze(-1), self.eta2).squeeze(-1)  # [A, N]
            if not sparse:
                self.w += normalised_update(h, obs, self.w, self.eta)  # [A, N, D]
            return torch.where(mask, target - before, torch.zeros_like(before))  # [A, M]
        g = self._soft_weights_(d2).mul_(m)  # [A, M, N]
        before = torch.bmm(g, self.v.unsqueeze(-1)).squeeze(-1)  # [A, M]
        # the readout's own weights share the TD error (semi-gradient of (y - V)^2): pulling every
        # neighbour toward y instead would drag the successor's neuron toward r + V(s') and drift down
        err = (target - before).unsqueeze(-1) * m  # [A, M, 1]
        den = g.sum(dim=1).unsqueeze(-1).clamp_min(1.0)  # [A, N, 1]
        dv = self.eta2.view(-1, 1, 1) * torch.bmm(g.transpose(1, 2), err) / den  # [A, N, 1]
        self.v += dv.squeeze(-1)  # [A, N]
        if not self._sparse_refine(obs, c, mask):  # the dense eq. 3: only then the [A, M, N] neighbourhood rows
            h = self._h_rows(c) if every else self._h_rows(c).mul_(m)  # [A, M, N]
            self.w += normalised_update(h, obs, self.w, self.eta)  # [A, N, D]
        return torch.where(mask, target - before, torch.zeros_like(before))  # [A, M]

    def _sparse_refine(self, obs: torch.Tensor, c: torch.Tensor, mask: torch.Tensor) -> bool:
        """Eq. 3 toward obs [A, M, D] with winners c [A, M] by ``sparse_refine``; False: the caller runs it dense.

        Over the neurons with a nonzero weight only, where that gives the dense update's floats.
        """
        if not sparse_refine(self.w, obs, self._h_tab, self._h_idx, c, mask, self.eta, normalised_update):
            return False
        # written through numpy: the version moves by hand, so what is kept per version of w is renewed
        torch.autograd.graph.increment_version(self.w)
        return True

    # -- bookkeeping -----------------------------------------------------------------------------------------
    def num_parameters(self) -> int:
        """Prototypes plus output weights of one agent's map."""
        n, d = self.w.shape[1], self.w.shape[2]
        return n * d + n

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Copies of ``w``, ``v`` and ``tau`` for checkpoints."""
        return {"w": self.w.clone(), "v": self.v.clone(), "tau": self.tau.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore ``w``, ``v`` and ``tau`` in place; a shape mismatch raises ``ValueError``."""
        for key in ("w", "v", "tau"):
            if state[key].shape != getattr(self, key).shape:
                raise ValueError(
                    f"SOM {key} shape {tuple(state[key].shape)} does not match {tuple(getattr(self, key).shape)}"
                )
        self.w.copy_(state["w"])
        self.v.copy_(state["v"])
        self.tau.copy_(state["tau"])
