"""PLIM pseudo-random sequences (docs/conventions.md section 1).

Conventions, shared with the firmware (``firmware/include/plim/seq.h``):

* A generating polynomial of degree M is an (M+1)-bit word: word bit i is the
  coefficient of x^i (x^7+x+1 is 0x83, written MSB first as ``10000011``).
* Written MSB first as a_0..a_M, the sequence obeys
  s[t+M] = XOR_{j<M} a_j s[t+j], starting s[0]=1, s[1..M-1]=0.
* The *ID* of a polynomial is its index among all primitive polynomials of
  degree M sorted by ascending word value.
* A *window* of M bits packed in an int has bit j = s[k+j] (LSB first);
  a reversed window has bit j = s[k-j].

Arithmetic: the recurrence's characteristic polynomial is the reciprocal
q(x) = x^M p(1/x) of the generating polynomial p, s[k] is the constant
coefficient of x^k mod q, and the window at k is a fixed linear image of
x^k mod q, so locating a window is a discrete logarithm in GF(2)[x]/q
(Pohlig-Hellman over the prime factors of 2^M-1, baby-step giant-step for the
large ones). Everything here is exact integer arithmetic; numpy is used for
bit arrays and to test many candidate polynomials at once.
"""

from __future__ import annotations

import functools
import math
from typing import Dict, List, Sequence as Seq, Tuple

import numpy as np

MIN_DEGREE = 7
MAX_DEGREE = 24
DEFAULT_DEGREE = 16
DEFAULT_ID = 0


class SequenceError(ValueError):
    """A request outside what a family allows; the message names the range."""


# --------------------------------------------------------------------------
# Integer helpers


def factorize(n: int) -> List[Tuple[int, int]]:
    """Prime factorisation of n as [(prime, exponent), ...], ascending."""
    out = []
    d = 2
    while d * d <= n:
        if n % d == 0:
            e = 0
            while n % d == 0:
                n //= d
                e += 1
            out.append((d, e))
        d += 1
    if n > 1:
        out.append((n, 1))
    return out


def check_degree(degree: int) -> int:
    if not isinstance(degree, (int, np.integer)) or not MIN_DEGREE <= degree <= MAX_DEGREE:
        raise SequenceError(
            f"degree must be in {MIN_DEGREE}..{MAX_DEGREE} (got {degree})")
    return int(degree)


def period(degree: int) -> int:
    """Sequence period 2^M - 1 in bits."""
    return (1 << check_degree(degree)) - 1


def family_size(degree: int) -> int:
    """Number of primitive polynomials of degree M: phi(2^M-1)/M."""
    n = period(degree)
    phi = n
    for p, _ in factorize(n):
        phi = phi // p * (p - 1)
    return phi // degree


def reciprocal(poly: int, degree: int) -> int:
    """x^M p(1/x): the (M+1)-bit word reversed."""
    return int(format(poly, f"0{degree + 1}b")[::-1], 2)


def poly_binary(poly: int, degree: int) -> str:
    """The polynomial written MSB first, as in the report's tables."""
    return format(poly, f"0{degree + 1}b")


# --------------------------------------------------------------------------
# GF(2)[x] arithmetic on Python ints


def _mulmod(a: int, b: int, mod: int, degree: int) -> int:
    r = 0
    top = 1 << degree
    while b:
        if b & 1:
            r ^= a
        b >>= 1
        a <<= 1
        if a & top:
            a ^= mod
    return r


def _powmod(a: int, e: int, mod: int, degree: int) -> int:
    r = 1
    while e:
        if e & 1:
            r = _mulmod(r, a, mod, degree)
        a = _mulmod(a, a, mod, degree)
        e >>= 1
    return r


def is_primitive(poly: int, degree: int) -> bool:
    """True when poly is a primitive polynomial of exactly this degree."""
    degree = check_degree(degree)
    if poly >> degree != 1 or not poly & 1:
        return False
    n = (1 << degree) - 1
    if _powmod(2, n, poly, degree) != 1:
        return False
    return all(_powmod(2, n // p, poly, degree) != 1 for p, _ in factorize(n))


# --------------------------------------------------------------------------
# Enumeration of primitive polynomials (vectorised over candidates)

_SPREAD = np.array([int(format(i, "b"), 4) for i in range(256)], dtype=np.uint64)


def _vec_sqmod(a: np.ndarray, mod: np.ndarray, degree: int) -> np.ndarray:
    sq = (_SPREAD[a & 0xFF] | (_SPREAD[(a >> 8) & 0xFF] << 16)
          | (_SPREAD[(a >> 16) & 0xFF] << 32))
    return _vec_reduce(sq, mod, degree)


def _vec_reduce(v: np.ndarray, mod: np.ndarray, degree: int) -> np.ndarray:
    one = np.uint64(1)
    for i in range(2 * degree - 2, degree - 1, -1):
        bit = (v >> np.uint64(i)) & one
        v = v ^ (bit * (mod << np.uint64(i - degree)))
    return v


def _vec_pow_x(e: int, mod: np.ndarray, degree: int) -> np.ndarray:
    """x^e mod each modulus, left-to-right square and multiply."""
    r = np.ones_like(mod)
    top = np.uint64(1 << degree)
    for bit in format(e, "b"):
        r = _vec_sqmod(r, mod, degree)
        if bit == "1":
            r = r << np.uint64(1)
            r = np.where(r & top, r ^ mod, r)
    return r


def _primitive_among(cands: np.ndarray, degree: int) -> np.ndarray:
    n = (1 << degree) - 1
    x = np.full_like(cands, 2)
    r = x.copy()
    for _ in range(degree):
        r = _vec_sqmod(r, cands, degree)
    cands = cands[r == x]  # x^(2^M) = x: all factors of degree dividing M
    for p, _ in factorize(n):
        if not len(cands):
            break
        cands = cands[_vec_pow_x(n // p, cands, degree) != 1]
    return cands


@functools.lru_cache(maxsize=None)
def _primitive_polys(degree: int) -> np.ndarray:
    base = 1 << degree
    chunk = 1 << 20
    out = []
    half = 1 << (degree - 1)  # candidates base + 2*i + 1, i < half
    for lo in range(0, half, chunk):
        i = np.arange(lo, min(half, lo + chunk), dtype=np.uint64)
        out.append(_primitive_among(np.uint64(base + 1) + (i << np.uint64(1)), degree))
    polys = np.concatenate(out).astype(np.uint32)
    polys.setflags(write=False)
    return polys


def primitive_polys(degree: int) -> np.ndarray:
    """All primitive polynomials of degree M, ascending (index = ID)."""
    return _primitive_polys(check_degree(degree))


@functools.lru_cache(maxsize=None)
def _first_polys(degree: int, count: int) -> Tuple[int, ...]:
    base = 1 << degree
    found: List[int] = []
    lo = 0
    chunk = 4096
    while len(found) < count:
        i = np.arange(lo, lo + chunk, dtype=np.uint64)
        found.extend(int(p) for p in _primitive_among(np.uint64(base + 1) + (i << np.uint64(1)), degree))
        lo += chunk
    return tuple(found[:count])


def poly_for_id(degree: int, ident: int) -> int:
    """The generating polynomial with this ID in family M."""
    degree = check_degree(degree)
    size = family_size(degree)
    if not isinstance(ident, (int, np.integer)) or not 0 <= ident < size:
        raise SequenceError(
            f"ID must be in 0..{size - 1} for degree {degree} (got {ident})")
    if ident < 64:
        return _first_polys(degree, int(ident) + 1)[ident]
    return int(primitive_polys(degree)[ident])


def id_of_poly(poly: int, degree: int) -> int:
    """The ID of a primitive polynomial (SequenceError when not primitive)."""
    if not is_primitive(poly, degree):
        raise SequenceError(
            f"0x{poly:X} is not a primitive polynomial of degree {degree}")
    return int(np.searchsorted(primitive_polys(degree), poly))


# --------------------------------------------------------------------------
# One sequence


class Sequence:
    """The m-sequence of one primitive polynomial.

    ``bit(k)`` and ``state(k)`` jump ahead in O(M log k); ``window`` steps the
    shift register from there; ``locate`` is the inverse of ``state``.
    """

    def __init__(self, degree: int = DEFAULT_DEGREE, poly: int | None = None,
                 ident: int | None = None):
        self.degree = check_degree(degree)
        if poly is None:
            poly = poly_for_id(self.degree, DEFAULT_ID if ident is None else ident)
        elif not is_primitive(poly, self.degree):
            raise SequenceError(
                f"0x{poly:X} is not a primitive polynomial of degree {self.degree}")
        self.poly = int(poly)
        self.ident = ident
        self.period = (1 << self.degree) - 1
        self.recip = reciprocal(self.poly, self.degree)
        self.taps = self.recip & self.period  # bit j = a_j
        m = self.degree
        # First 2M-1 bits (s[0..2M-2]) give the window of any field element.
        state = 1
        head = 0
        for t in range(2 * m - 1):
            head |= (state & 1) << t
            state = self._step(state)
        self._head = head
        self._inv = self._invert_hankel()
        n = self.period
        self._factors = factorize(n)
        self._bsgs: Dict[int, Tuple[int, Dict[int, int], int]] = {}

    # -- shift register -----------------------------------------------------
    def _step(self, state: int) -> int:
        """Advance a packed window (bit j = s[t+j]) by one bit."""
        new = (state & self.taps).bit_count() & 1
        return (state >> 1) | (new << (self.degree - 1))

    def _state_of(self, r: int) -> int:
        """Window of the field element r (window at k for r = x^k mod q)."""
        mask = self.period
        st = 0
        for i in range(self.degree):
            st |= ((r & (self._head >> i) & mask).bit_count() & 1) << i
        return st

    def _invert_hankel(self) -> List[int]:
        m = self.degree
        # column j of A is the window of x^j; solve A r = w by elimination.
        cols = [self._state_of(1 << j) for j in range(m)]
        # rows: row i has bit j = A[i][j]; augmented with identity.
        rows = []
        for i in range(m):
            row = 0
            for j in range(m):
                row |= ((cols[j] >> i) & 1) << j
            rows.append([row, 1 << i])
        for c in range(m):
            piv = next(i for i in range(c, m) if rows[i][0] >> c & 1)
            rows[c], rows[piv] = rows[piv], rows[c]
            for i in range(m):
                if i != c and rows[i][0] >> c & 1:
                    rows[i][0] ^= rows[c][0]
                    rows[i][1] ^= rows[c][1]
        # rows[c][1] is row c of A^-1: r bit c = parity(rows[c][1] & w)
        return [rows[c][1] for c in range(m)]

    # -- queries ------------------------------------------------------------
    def _check_index(self, k: int) -> int:
        if not isinstance(k, (int, np.integer)) or not 0 <= k < self.period:
            raise SequenceError(
                f"bit index must be in 0..{self.period - 1} (got {k})")
        return int(k)

    def _xk(self, k: int) -> int:
        return _powmod(2, k, self.recip, self.degree)

    def bit(self, k: int) -> int:
        """s[k] for 0 <= k < period."""
        return self._xk(self._check_index(k)) & 1

    def state(self, k: int) -> int:
        """Packed window at k: bit j = s[k+j], j < M."""
        return self._state_of(self._xk(self._check_index(k)))

    def window(self, start: int, count: int) -> np.ndarray:
        """count bits from s[start] as a uint8 array (wraps around the period)."""
        start = self._check_index(start)
        if not isinstance(count, (int, np.integer)) or count < 0:
            raise SequenceError(f"count must be 0 or more (got {count})")
        out = np.empty(int(count), dtype=np.uint8)
        st = self.state(start)
        step = self._step
        for t in range(int(count)):
            out[t] = st & 1
            st = step(st)
        return out

    def full(self) -> np.ndarray:
        """One whole period from s[0]."""
        return self.window(0, self.period)

    def locate(self, window: int | Seq[int], reverse: bool = False) -> int:
        """Bit index k of an M-bit window.

        Forward: bit j of the window is s[k+j]; reverse: s[k-j] (the window was
        read against the sequence's direction). A window given as a bit list
        has element j = bit j. Raises SequenceError for the all-zero window,
        which no m-sequence contains.
        """
        m = self.degree
        if not isinstance(window, (int, np.integer)):
            bits = [int(b) for b in window]
            if len(bits) != m or any(b not in (0, 1) for b in bits):
                raise SequenceError(f"window must be {m} bits of 0/1")
            window = sum(b << j for j, b in enumerate(bits))
        window = int(window)
        if not 0 < window <= self.period:
            raise SequenceError(
                f"window must be a nonzero {m}-bit value (got {window})")
        if reverse:
            window = int(format(window, f"0{m}b")[::-1], 2)
        r = 0
        for c in range(m):
            r |= ((self._inv[c] & window).bit_count() & 1) << c
        k = self._dlog(r)
        if reverse:
            k = (k + m - 1) % self.period
        return k

    # -- discrete logarithm in GF(2)[x]/q -----------------------------------
    def _dlog(self, h: int) -> int:
        n = self.period
        mod, m = self.recip, self.degree
        residues = []
        for p, e in self._factors:
            pe = p ** e
            g_i = _powmod(2, n // pe, mod, m)
            h_i = _powmod(h, n // pe, mod, m)
            gamma = _powmod(g_i, p ** (e - 1), mod, m)
            x = 0
            for j in range(e):
                # strip what is known, project to the order-p subgroup
                t = _mulmod(h_i, _powmod(g_i, (pe - x) % pe, mod, m), mod, m)
                t = _powmod(t, p ** (e - 1 - j), mod, m)
                x += self._dlog_prime(gamma, t, p) * p ** j
            residues.append((x, pe))
        k = 0
        for x, pe in residues:
            ni = n // pe
            k += x * ni * pow(ni, -1, pe)
        return k % n

    def _dlog_prime(self, gamma: int, t: int, p: int) -> int:
        mod, m = self.recip, self.degree
        if p not in self._bsgs:
            step = math.isqrt(p - 1) + 1
            baby = {}
            g = 1
            for j in range(step):
                baby.setdefault(g, j)
                g = _mulmod(g, gamma, mod, m)
            giant = _powmod(gamma, p - step, mod, m)  # gamma^-step
            self._bsgs[p] = (step, baby, giant)
        step, baby, giant = self._bsgs[p]
        for i in range(step + 1):
            if t in baby:
                return (i * step + baby[t]) % p
            t = _mulmod(t, giant, mod, m)
        raise SequenceError("element outside the group (internal error)")
