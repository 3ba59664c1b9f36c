"""Sums of fractional operators over several inputs, stepped in two halves: ``history()`` then ``commit(x)``.

A sum bank has ``inputs`` terms, term i being the operator ``op_i`` (kind, order) on its own input ``x_i`` and
adding into output channel ``channel[i]``: ``y_c = sum_{i: channel[i] = c} op_i[x_i]``. Every operator here is
linear and causal with a fixed step, so its value at t_n splits into a part fixed by earlier samples and one
proportional to the new sample:

    y_n = history_n + sum_i gain_i x_(n,i)        (per channel)

``history()`` returns the first part before x_n is known; ``gain`` holds the second's coefficients for this
step (a tuple per input; it changes after the first sample, where every scheme here has its own start);
``commit(x_n)`` feeds the sample and advances. ``step(x)`` is exactly those three. Why: a controller whose
inputs depend on other outputs of the same tick (PTFSMC's reaching term is a function of σ) can compute all of
a tick's operators with one ``history`` and one ``commit``, and do the two multiply-adds per term in scalar
arithmetic, instead of one bank ``step`` per stage.

Engines:

- :class:`ExpSum` for operators that are sums of one-pole recursions (:class:`.sumexp.Channel`: ``sumexp``,
  ``oustaloup``). Terms of one channel whose kernels are identical (same rates and weights, compared exactly)
  share one state vector, ``u <- E u + sum_t (p_t f_(t,n-1) + q_t f_(t,n))`` with history ``w.u``: for sumexp
  ``I^a`` and ``D^(1-a)`` use the same kernel ``t^(a-1)/Gamma(a)``, so PTFSMC's σ needs one state, not two.
  State vectors of identical operators (same kernel and terms, other inputs) are columns of one matrix, with
  every group's inputs beside them: a tick costs one matrix product for the history and one for the update,
  whatever the number of channels (layout in :class:`ExpSum`). Fewer numpy calls is what counts: at these
  sizes each call costs more than its arithmetic.
- :class:`GLSum` for Grünwald-Letnikov terms: a :class:`.grunwald.GLBank` of the terms, summed per channel.
"""

from __future__ import annotations

import numpy as np

from .grunwald import GLBank
from .sumexp import _FLUSH_BELOW, Channel


def _start_gain(terms: list[Channel]) -> tuple[float, ...]:
    """Gain on the first sample: ``first`` (a Caputo term sees x_0 - x_0 = 0 there)."""
    return tuple(0.0 if t.caputo else t.first for t in terms)


class _Split:
    """``step`` in terms of ``history``, ``gain`` and ``commit`` (shared by the engines)."""

    channels: int
    gain: tuple[float, ...]
    _channel: np.ndarray

    def step(self, x) -> np.ndarray:
        """Feed x_n (shape (inputs,)); return y_n (shape (channels,), a new array): history + gains · x_n."""
        y = self.history()
        y += np.bincount(self._channel, np.multiply(self.gain, x), minlength=self.channels)
        self.commit(x)
        return y


class ExpSum(_Split):
    """Sum bank of one-pole-recursion terms (module docstring); ``channel[i]`` is term i's output channel.

    Layout: one matrix ``S`` with G·C columns (G groups of at most C columns; padding is zero and stays zero):
    rows 0..K hold the states U (kernels of at most K exponentials), then each group's two input slots of T
    rows (at most T terms per column; the newest sample alternates between the slots, so nothing is copied),
    then each group's T rows of Caputo start values x_0 (the slots hold ``x - x_0``, as in :class:`ExpBank`).
    A group's input rows are non-zero only in its own columns, so each half of a step is one matrix product
    over all groups: ``history = mix @ (W_slot @ S)`` (``mix`` picks each column's own group row and sums a
    channel's columns), ``U <- E * U + PQ_slot @ slots``.
    """

    def __init__(self, terms: list[Channel], channel: list[int]):
        self.inputs = nt = len(terms)
        self.channels = nc = max(channel) + 1
        self._channel = np.asarray(channel, dtype=np.intp)
        self._start = _start_gain(terms)
        self._running = tuple(t.c_new for t in terms)
        # columns: per channel, its terms grouped by identical kernel (one state vector each)
        columns: dict = {}
        for i, (t, c) in enumerate(zip(terms, channel)):
            columns.setdefault((c, t.decay.tobytes(), t.w.tobytes()), []).append(i)
        # groups: columns of identical operators (same kernel, same term designs in the same order)
        groups: dict = {}
        for (c, *kernel), idx in columns.items():
            groups.setdefault((*kernel, tuple(terms[i].key for i in idx)), []).append((c, idx))
        groups = list(groups.values())
        ng = len(groups)
        k = max(len(terms[g[0][1][0]].decay) for g in groups)
        tm = max(len(g[0][1]) for g in groups)
        cm = max(len(g) for g in groups)
        self._s = np.zeros((k + 3 * tm * ng, ng * cm))
        self._decay = np.zeros((k, ng * cm))
        self._w = np.zeros((2, ng, len(self._s)))  # [slot of the newest sample]
        self._pq = np.zeros((2, k, 2 * tm * ng))
        self._put = np.zeros((2, nt), dtype=np.intp)  # flat index in S of input i, per slot
        self._put_x0 = np.zeros(nt, dtype=np.intp)
        self._mix = np.zeros((nc, ng * ng * cm))
        for g, cols in enumerate(groups):
            design = [terms[i] for i in cols[0][1]]
            kg = len(design[0].decay)
            slots = (k + 2 * tm * g, k + 2 * tm * g + tm)
            x0 = k + 2 * tm * ng + tm * g
            self._decay[:kg, g * cm : g * cm + len(cols)] = design[0].decay[:, None]
            for new in (0, 1):
                old = 1 - new
                self._w[new, g, :kg] = design[0].w
                for j, t in enumerate(design):
                    self._w[new, g, slots[old] + j] = t.c_old
                    self._w[new, g, x0 + j] = -t.c_new if t.caputo else 0.0  # c_new (x_n - x_0)
                    self._pq[new, :kg, slots[new] - k + j] = t.q
                    self._pq[new, :kg, slots[old] - k + j] = t.p
            for col, (c, idx) in enumerate(cols):
                at = g * cm + col
                self._mix[c, g * ng * cm + at] = 1.0
                for j, i in enumerate(idx):
                    for slot in (0, 1):
                        self._put[slot, i] = np.ravel_multi_index((slots[slot] + j, at), self._s.shape)
                    self._put_x0[i] = np.ravel_multi_index((x0 + j, at), self._s.shape)
        self._caputo = np.array([t.caputo for t in terms], dtype=float)
        self._any_caputo = bool(self._caputo.any())
        self._flat = self._s.reshape(-1)
        self._put_slot = tuple(self._put)
        self._w_slot = tuple(self._w)
        self._pq_slot = tuple(self._pq)
        self._u = self._s[:k]
        self._slots = self._s[k : k + 2 * tm * ng]
        self._hist = np.zeros((ng, ng * cm))
        self._hist_flat = self._hist.reshape(-1)
        self._tmp = np.zeros((k, ng * cm))
        self.reset()

    def __setstate__(self, state: dict) -> None:
        """After a copy or an unpickling: ``_flat``, ``_u``, ``_slots`` and ``_hist_flat`` are views of ``_s`` and
        ``_hist`` (commit writes through them), which copy.deepcopy and pickle turn into separate arrays."""
        self.__dict__.update(state)
        k, ns = self._u.shape[0], self._slots.shape[0]
        self._flat = self._s.reshape(-1)
        self._u = self._s[:k]
        self._slots = self._s[k : k + ns]
        self._hist_flat = self._hist.reshape(-1)

    def reset(self) -> None:
        """Forget all history (zero initial state)."""
        self._s[:] = 0.0
        self._x0 = np.zeros(self.inputs)
        self.gain = self._start
        self._slot = 0
        self._count = 0

    def history(self) -> np.ndarray:
        """The part of y_n fixed by the samples before x_n, shape (channels,) (a new array)."""
        np.dot(self._w_slot[self._slot], self._s, out=self._hist)  # np.dot: less call overhead than matmul
        return np.dot(self._mix, self._hist_flat)

    def commit(self, x) -> None:
        """Feed x_n (shape (inputs,)) and advance one step."""
        slot = self._slot
        self._slot = 1 - slot
        if not self._count:  # the first sample only starts the history (and is the Caputo x_0)
            self._x0 = np.multiply(x, self._caputo)
            self._flat[self._put_x0] = self._x0
            self._flat[self._put_slot[slot]] = np.subtract(x, self._x0)
            self.gain = self._running
            self._count = 1
            return
        self._flat[self._put_slot[slot]] = np.subtract(x, self._x0) if self._any_caputo else x
        u = self._u
        u *= self._decay
        np.dot(self._pq_slot[slot], self._slots, out=self._tmp)
        u += self._tmp
        self._count += 1
        if not self._count & 255:  # states decaying under a constant input would turn subnormal (slow)
            np.copyto(u, 0.0, where=np.abs(u) < _FLUSH_BELOW)


class GLSum(_Split):
    """Sum bank of Grünwald-Letnikov terms: one :class:`.grunwald.GLBank` channel per term, summed per channel."""

    def __init__(self, bank: GLBank, channel: list[int]):
        self._bank = bank
        self.inputs = len(channel)
        self.channels = nc = max(channel) + 1
        self._channel = np.asarray(channel, dtype=np.intp)
        self._mix = np.zeros((nc, self.inputs))
        self._mix[self._channel, np.arange(self.inputs)] = 1.0

    @property
    def gain(self) -> tuple[float, ...]:
        return self._bank.gain

    def reset(self) -> None:
        """Forget all history."""
        self._bank.reset()

    def history(self) -> np.ndarray:
        """The part of y_n fixed by the samples before x_n, shape (channels,) (a new array)."""
        return self._mix @ self._bank.history()

    def commit(self, x) -> None:
        """Feed x_n (shape (inputs,)) and advance one step."""
        self._bank.commit(x)
